"""Reference grasps synthesised from the mesh, for objects without a hand-made one.

The paper's reference grasps are hand-crafted (Sec. III-B); for any other object this
plans one the same way a person would, in four steps, all at zero pose error:

1. Candidates (sim world, the object at its canonical resting pose C): approach directions
   from above and from the side (8 azimuths, level and tilted 20 and 45 deg down), each
   with closing axes perpendicular to it: horizontal for side approaches (a finger under
   the object would hit the table), and for the Franka Hand at 45 deg also in the
   approach's vertical plane (a plate's or lever's edge with room under it).
2. Geometric filter (no simulation): the open hand's collision boxes (read from the compiled
   MuJoCo model) are swept along the approach until they would first touch the object's
   collision hulls or the table (``advance_until_contact``); the hand stops ``gap`` short
   of that. A parallel-gripper candidate then needs an antipodal contact pair between its
   pads: hull surface in the pad slab, narrower than the stroke, with both extreme sides'
   normals inside the friction cone about the closing axis (``pad_contacts``), re-centred
   between the pads. An enveloping (underactuated) candidate is aimed through the centroid.
   Candidates are scored by geometry alone (``geometric_score``: antipodal quality, pad
   coverage, lever arm of gravity about the grasp).
3. The best few, kept diverse (``diverse``) and alternating top and side approaches
   (``interleave_families``), are simulated at zero error with the real trial; a light
   object the underactuated hand loses on the lift is retried with a gentler pull (as the
   hand-made grasps of the light toys do).
4. Robustness: each success is re-run under a fixed, cheap subset of the perturbations
   validate-grasps bisects (``PERTURBATIONS``: 10 mm offsets along the three hand axes, both
   signs, and 10 deg turns about the approach axis, both signs); the grasp with the most
   successes wins (ties: the geometric score).

Frames and conventions are those of plan.py; the chosen grasp is given in the model frame
(mm) exactly like a reference_grasps/*.yaml entry.
"""
from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
import trimesh

from grasp_eval_core.se3 import inv_T, make_T

from .plan import ReferenceGrasp, hand_frame

PLANNER_VERSION = 3  # part of the cache key: bump when the planner's choices change

# Fixed robustness probe, a subset of validate-grasps' margins: (name, offset m, rotvec rad)
# in hand axes about the grasp centre.
_D, _A = 0.010, np.radians(10.0)
PERTURBATIONS: tuple[tuple[str, tuple[float, float, float], tuple[float, float, float]], ...] = (
    ("offset +x 10 mm", (_D, 0, 0), (0, 0, 0)), ("offset -x 10 mm", (-_D, 0, 0), (0, 0, 0)),
    ("offset +y 10 mm", (0, _D, 0), (0, 0, 0)), ("offset -y 10 mm", (0, -_D, 0), (0, 0, 0)),
    ("offset +z 10 mm", (0, 0, _D), (0, 0, 0)), ("offset -z 10 mm", (0, 0, -_D), (0, 0, 0)),
    ("turn +z 10 deg", (0, 0, 0), (0, 0, _A)), ("turn -z 10 deg", (0, 0, 0), (0, 0, -_A)),
)


@dataclass(frozen=True)
class SynthesisSettings:
    """How many candidates of each kind, and how many to simulate (the cost knobs)."""

    side_azimuths: int = 8
    side_tilts_deg: tuple[float, ...] = (0.0, 20.0, 45.0)
    in_plane_closing_min_tilt_deg: float = 40.0
    top_closings_parallel: int = 6  # closing axes over 180 deg for a top approach
    top_closings_enveloping: int = 4
    lateral_step_m: float = 0.02  # parallel: grasp lines this far apart along hand x ...
    max_lateral_offsets: int = 9  # ... at most this many, nearest the centroid
    side_heights: tuple[float, ...] = (0.35, 0.5, 0.65)  # parallel: fractions of the height
    gap_parallel_m: float = 0.006  # hand stops this short of first contact on approach
    gaps_enveloping_m: tuple[float, ...] = (0.012, 0.028)  # palm short of the object
    max_palm_extra_m: float = 0.06  # palm may end this much farther off (fingertips down
    # beside a low object first: the egg box's hand-made grasp has its palm 48 mm over it)
    stroke_clearance_m: float = 0.006  # each pad clears the object by this when open
    friction_cone_deg: float = 35.0  # antipodal: contact normals within this of the axis
    surface_samples: int = 4000  # points on the collision hulls (fixed seed)
    max_simulated: int = 6  # zero-error trials at most
    robust_candidates: int = 2  # successes probed with PERTURBATIONS
    standoff_m: float = 0.06  # as every hand-made grasp
    lift_m: float = 0.10
    gentle_close: float = 0.3  # underactuated retry command for light objects
    gentle_below_kg: float = 0.2

    def key(self) -> dict[str, Any]:
        return asdict(self)


DEFAULT_SETTINGS = SynthesisSettings()


# --- the open hand as boxes -----------------------------------------------------------------

@dataclass(frozen=True)
class HandBoxes:
    """The open hand's collision geometry as oriented boxes in the hand frame {H}."""

    centers: np.ndarray  # (B, 3)
    rotations: np.ndarray  # (B, 3, 3) box-to-hand
    halves: np.ndarray  # (B, 3)
    pad: np.ndarray | None  # parallel: (B,) mask of the pad boxes
    tcp_offset: float

    def inflated(self, margin: float) -> "HandBoxes":
        return replace(self, halves=self.halves + margin)

    def corners(self) -> np.ndarray:
        """(8B, 3) box corners in {H}."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        local = signs[None, :, :] * self.halves[:, None, :]  # (B, 8, 3)
        return (np.einsum("bij,bkj->bki", self.rotations, local) + self.centers[:, None, :]).reshape(-1, 3)


def advance_until_contact(points_h: np.ndarray, boxes: HandBoxes) -> np.ndarray:
    """Per point (in {H}, the hand at its start pose), how far the hand can move along its
    +z before one of its boxes reaches the point (inf: never). Per box, only the points in
    its footprint across z can meet it (a cheap 2-D test first); an axis-aligned box then
    takes them at its front face, a turned one by the slab test of the ray p - t e_z."""
    out = np.full(len(points_h), np.inf)
    for c, R, h in zip(boxes.centers, boxes.rotations, boxes.halves):
        reach = np.abs(R) @ h  # the box's bounding half sizes in {H}
        d = points_h - c
        near = np.flatnonzero((np.abs(d[:, 0]) <= reach[0]) & (np.abs(d[:, 1]) <= reach[1])
                              & (d[:, 2] >= -reach[2]))
        if len(near) == 0:
            continue
        if np.allclose(np.abs(R), np.eye(3), atol=1e-9):  # aligned: the footprint is exact
            t = np.maximum(d[near, 2] - reach[2], 0.0)
        else:
            p = d[near] @ R  # into the box frame
            v = -R[2, :]  # the point's motion (-e_z of {H}) in the box frame
            with np.errstate(divide="ignore", invalid="ignore"):
                t1, t2 = (-h - p) / v, (h - p) / v
            lo, hi = np.minimum(t1, t2), np.maximum(t1, t2)
            flat = np.abs(v) < 1e-12
            inside = np.abs(p) <= h
            lo = np.where(flat, np.where(inside, -np.inf, np.inf), lo)
            hi = np.where(flat, np.where(inside, np.inf, -np.inf), hi)
            t_in, t_out = lo.max(axis=1), hi.min(axis=1)
            t = np.where((t_in <= t_out) & (t_out >= 0), np.maximum(t_in, 0.0), np.inf)
        out[near] = np.minimum(out[near], t)
    return out


def table_advance(T_hand: np.ndarray, boxes: HandBoxes, clearance: float) -> float:
    """How far the hand can move along its +z before a box corner comes within
    ``clearance`` of the table (z = 0 of the sim world)."""
    corners = (T_hand[:3, :3] @ boxes.corners().T).T + T_hand[:3, 3]
    a_z = float(T_hand[2, 2])
    if np.any(corners[:, 2] < clearance):
        return 0.0
    if a_z >= -1e-9:
        return np.inf
    return float(np.min((corners[:, 2] - clearance) / -a_z))


# --- candidates -----------------------------------------------------------------------------

@dataclass
class Candidate:
    """One grasp candidate in the sim world (hand pose = flange, as plan.py)."""

    family: str  # "top" or "side"
    T_hand: np.ndarray  # sim-from-hand at the grasp
    score: float = 0.0
    width_m: float = float("nan")  # parallel: object width between the pads
    antipodal: float = float("nan")  # parallel: worst normal alignment (cosine)
    lever_m: float = float("nan")  # gravity's lever arm about the grasp
    sim: dict[str, Any] = field(default_factory=dict)  # extra geometric measures (coverage, gap)

    @property
    def approach(self) -> np.ndarray:
        return self.T_hand[:3, 2]

    @property
    def closing(self) -> np.ndarray:
        return self.T_hand[:3, 1]


def approach_frames(gripper: str, s: SynthesisSettings) -> list[tuple[str, np.ndarray]]:
    """(family, R) hand rotations in the sim world: z the approach, y the closing axis."""
    out: list[tuple[str, np.ndarray]] = []
    n_top = s.top_closings_parallel if gripper == "parallel" else s.top_closings_enveloping
    for k in range(n_top):
        th = np.pi * k / n_top
        out.append(("top", hand_frame([0, 0, -1], [np.cos(th), np.sin(th), 0.0])))
    for k in range(s.side_azimuths):
        phi = 2 * np.pi * k / s.side_azimuths
        inward = -np.array([np.cos(phi), np.sin(phi), 0.0])
        closing = np.array([-np.sin(phi), np.cos(phi), 0.0])
        for tilt in s.side_tilts_deg:
            if gripper != "parallel" and tilt >= s.in_plane_closing_min_tilt_deg:
                continue  # steep approaches serve the in-plane pinch only
            t = np.radians(tilt)
            approach = np.cos(t) * inward + [0, 0, -np.sin(t)]
            out.append(("side", hand_frame(approach, closing)))
            if gripper == "parallel" and tilt >= s.in_plane_closing_min_tilt_deg:
                # closing in the approach's vertical plane: pinches a plate or lever edge
                # that has room under it (the table check drops those without)
                out.append(("side", hand_frame(approach, np.cross(closing, approach))))
    return out


def pad_contacts(points_h: np.ndarray, normals_h: np.ndarray, boxes: HandBoxes,
                 friction_cone_deg: float, band: float = 0.002) -> dict[str, float] | None:
    """The antipodal contact pair between a parallel gripper's pads, the hand at the grasp.

    Hull points in the pad slab (the pads' x and z extent, between the open pads): their
    extremes along the closing axis y are the two contacts. None when nothing is between the
    pads. Returns the width, the centre (y) and the antipodal quality: the smaller, over the
    two sides, of the median cosine between the outward normals there and the closing axis;
    ``in_cone`` says if both sides are inside the friction cone (median normals)."""
    assert boxes.pad is not None
    c, h = boxes.centers[boxes.pad], boxes.halves[boxes.pad]
    x_half = float(np.max(h[:, 0]))
    z_lo, z_hi = float(np.min(c[:, 2] - h[:, 2])), float(np.max(c[:, 2] + h[:, 2]))
    y_in = float(np.min(np.abs(c[:, 1]) - h[:, 1]))  # inner faces of the open pads
    sel = (np.abs(points_h[:, 0]) <= x_half) & (points_h[:, 2] >= z_lo) & (points_h[:, 2] <= z_hi) \
        & (np.abs(points_h[:, 1]) < y_in)
    if np.count_nonzero(sel) < 4:
        return None
    p, n = points_h[sel], normals_h[sel]
    y_min, y_max = float(p[:, 1].min()), float(p[:, 1].max())
    hi, lo = p[:, 1] >= y_max - band, p[:, 1] <= y_min + band
    # median: a few hull-corner normals (averaged over the faces there) do not decide
    q_hi, q_lo = float(np.median(n[hi, 1])), float(np.median(-n[lo, 1]))
    quality = min(q_hi, q_lo)
    coverage = float(np.ptp(p[:, 2]) / max(z_hi - z_lo, 1e-9))  # how much of the pad height
    return {"width": y_max - y_min, "center_y": 0.5 * (y_min + y_max), "antipodal": quality,
            "in_cone": float(quality >= np.cos(np.radians(friction_cone_deg))),
            "coverage": min(1.0, coverage), "n": float(len(p))}


def lever_arm(T_hand: np.ndarray, com: np.ndarray, tcp_offset: float, gripper: str) -> float:
    """Gravity's lever about the grasp: for a pinch, the centroid's horizontal distance from
    the closing axis through the grasp centre (the pads resist that turn only by torsional
    friction); for an envelope, its distance from the approach line."""
    tcp = T_hand[:3, 3] + tcp_offset * T_hand[:3, 2]
    axis = T_hand[:3, 1] if gripper == "parallel" else T_hand[:3, 2]
    r = com - tcp
    r_perp = r - axis * (r @ axis)
    return float(np.linalg.norm(r_perp[:2]) if gripper == "parallel" else np.linalg.norm(r_perp))


def geometric_score(c: Candidate, gripper: str) -> float:
    """Higher is better; unitless. Pinch: antipodal quality and pad coverage, less the lever
    arm per 5 cm. Envelope: less the lever arm per 5 cm and a slight preference for a
    smaller palm gap (``sim["gap"]``) and for top approaches."""
    if gripper == "parallel":
        return float(c.antipodal + 0.5 * c.sim.get("coverage", 0.0) - c.lever_m / 0.05)
    return float(-c.lever_m / 0.05 - c.sim.get("gap", 0.0) / 0.05 + (0.1 if c.family == "top" else 0.0))


def place(R: np.ndarray, anchor: np.ndarray, points: np.ndarray, boxes: HandBoxes,
          table_clearance: float, gap: float, reach: float) -> tuple[np.ndarray, float] | None:
    """Hand pose (rotation R) whose grasp-centre line passes through ``anchor``, moved in
    along its approach until ``gap`` short of the first contact with ``points`` or the
    table. None if it would touch something already ``reach`` back from the anchor."""
    a = R[:, 2]
    tcp0 = anchor - reach * a
    T0 = make_T(R, tcp0 - boxes.tcp_offset * a)
    pts_h = (points - T0[:3, 3]) @ R  # into {H} at the start pose
    # the gap is kept from the object (its hulls are sampled); the table is exact
    t = min(float(np.min(advance_until_contact(pts_h, boxes), initial=np.inf)) - gap,
            table_advance(T0, boxes, table_clearance))
    if not np.isfinite(t):
        t = reach  # nothing in the way: stop with the grasp centre on the anchor
    t = min(t, reach + 0.03)
    if t <= 0:
        return None
    return make_T(R, T0[:3, 3] + t * a), t


def lateral_offsets(points: np.ndarray, com: np.ndarray, axis: np.ndarray,
                    s: SynthesisSettings) -> np.ndarray:
    """Offsets of the grasp line from the centroid along ``axis`` (the hand's x, across the
    pads): every ``lateral_step_m`` over the object's extent, so that a narrow feature far
    from the centroid (a handle, a lever) is among the candidates; the score's lever arm
    still prefers grasps near the centroid."""
    if abs(axis[2]) > 0.9:  # hand x vertical (a level side pinch): the heights cover it
        return np.zeros(1)
    along = (points - com) @ axis
    lo, hi = float(along.min()), float(along.max())
    steps = np.arange(np.ceil(lo / s.lateral_step_m), np.floor(hi / s.lateral_step_m) + 1)
    offsets = steps * s.lateral_step_m
    if len(offsets) > s.max_lateral_offsets:  # the ones nearest the centroid
        offsets = offsets[np.argsort(np.abs(offsets))[:s.max_lateral_offsets]]
    return np.sort(offsets) if len(offsets) else np.zeros(1)


def sample_candidates(gripper: str, points: np.ndarray, normals: np.ndarray, com: np.ndarray,
                      boxes: HandBoxes, s: SynthesisSettings = DEFAULT_SETTINGS,
                      table_clearance: float = 0.004) -> list[Candidate]:
    """Collision-free candidates (sim world), scored, best first. ``points``/``normals``:
    the collision hulls' surface; ``com``: the centroid at rest."""
    top_z = float(points[:, 2].max())
    reach = float(np.max(np.linalg.norm(points - com, axis=1))) + 0.25
    collide = boxes.inflated(0.001)  # 1 mm of slack against sampling gaps
    out: list[Candidate] = []
    for family, R in approach_frames(gripper, s):
        if gripper == "parallel":
            heights = s.side_heights if family == "side" else (None,)
            gaps = (s.gap_parallel_m,)
            x_offsets = lateral_offsets(points, com, R[:, 0], s)
        else:
            x_offsets, heights, gaps = (0.0,), (None,), s.gaps_enveloping_m
        for dx in x_offsets:
            for hfrac in heights:
                anchor = com + dx * R[:, 0]
                if hfrac is not None:
                    anchor = np.array([anchor[0], anchor[1], hfrac * top_z])
                for gap in gaps:
                    cand = _evaluate(gripper, family, R, anchor, points, normals, com, boxes,
                                     collide, s, table_clearance, gap, reach)
                    if cand is not None:
                        out.append(cand)
    out.sort(key=lambda c: -c.score)
    return out


def _evaluate(gripper: str, family: str, R: np.ndarray, anchor: np.ndarray, points: np.ndarray,
              normals: np.ndarray, com: np.ndarray, boxes: HandBoxes, collide: HandBoxes,
              s: SynthesisSettings, table_clearance: float, gap: float,
              reach: float) -> Candidate | None:
    placed = place(R, anchor, points, collide, table_clearance, gap, reach)
    if placed is None:
        return None
    T, _ = placed
    if gripper == "parallel":
        open_boxes = boxes.inflated(s.stroke_clearance_m - 0.001)
        for _ in range(2):  # centre the pads on the contact pair, then place again
            pts_h = (points - T[:3, 3]) @ R
            pc = pad_contacts(pts_h, normals @ R, open_boxes, s.friction_cone_deg)
            if pc is None:
                return None
            anchor = anchor + pc["center_y"] * R[:, 1]
            placed = place(R, anchor, points, collide, table_clearance, gap, reach)
            if placed is None:
                return None
            T, _ = placed
        pts_h = (points - T[:3, 3]) @ R
        pc = pad_contacts(pts_h, normals @ R, open_boxes, s.friction_cone_deg)
        if pc is None or not pc["in_cone"] or abs(pc["center_y"]) > 0.003:
            return None
        cand = Candidate(family, T, width_m=pc["width"], antipodal=pc["antipodal"],
                         lever_m=lever_arm(T, com, boxes.tcp_offset, gripper),
                         sim={"coverage": pc["coverage"]})
    else:
        # the palm must end near the object, not stopped far off by a fingertip or the table
        palm_to_object = _palm_clearance(T, points, boxes)
        if palm_to_object > gap + s.max_palm_extra_m:
            return None  # stopped far off (fingertips on the table): nothing to envelop
        cand = Candidate(family, T, lever_m=lever_arm(T, com, boxes.tcp_offset, gripper),
                         sim={"gap": min(palm_to_object, 1.0)})
    cand.score = geometric_score(cand, gripper)
    return cand


def _palm_clearance(T: np.ndarray, points: np.ndarray, boxes: HandBoxes) -> float:
    """Distance along the approach from the palm (the box holding the flange side) to the
    object within the palm's footprint (inf if none under it)."""
    pts_h = (points - T[:3, 3]) @ T[:3, :3]
    k = int(np.argmin(boxes.centers[:, 2]))  # the palm sits lowest along hand z
    palm_only = HandBoxes(boxes.centers[k:k + 1], boxes.rotations[k:k + 1], boxes.halves[k:k + 1],
                          None, boxes.tcp_offset)
    return float(np.min(advance_until_contact(pts_h, palm_only), initial=np.inf))


def diverse(cands: list[Candidate], n: int, min_turn_deg: float = 20.0,
            min_shift_m: float = 0.015) -> list[Candidate]:
    """The best ``n`` candidates, skipping any too close to one already taken (same
    approach and closing within ``min_turn_deg`` and position within ``min_shift_m``)."""
    taken: list[Candidate] = []
    cos_min = np.cos(np.radians(min_turn_deg))
    for c in cands:
        if all(not (abs(c.approach @ t.approach) > cos_min and abs(c.closing @ t.closing) > cos_min
                    and np.linalg.norm(c.T_hand[:3, 3] - t.T_hand[:3, 3]) < min_shift_m)
               for t in taken):
            taken.append(c)
        if len(taken) == n:
            break
    return taken


def interleave_families(cands: list[Candidate]) -> list[Candidate]:
    """Best first, but alternating top and side approaches, so that one failing kind of
    grasp (e.g. the same side grasp at four symmetric azimuths) cannot use up the
    simulation budget."""
    by_family: dict[str, list[Candidate]] = {}
    for c in cands:
        by_family.setdefault(c.family, []).append(c)
    out: list[Candidate] = []
    while any(by_family.values()):
        for fam in sorted(by_family, key=lambda f: -by_family[f][0].score if by_family[f] else 0.0):
            if by_family[fam]:
                out.append(by_family[fam].pop(0))
    return out


def rank(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Simulated candidates, best first: zero-error success, then the fraction of the
    robustness probe that succeeds, then the geometric score."""
    return sorted(results, key=lambda r: (not r["success"], -r.get("robustness", -1.0), -r["score"]))


# --- into a reference grasp -----------------------------------------------------------------

def to_grasp_entry(T_hand_sim: np.ndarray, C: np.ndarray, tcp_offset: float, standoff: float,
                   lift: float, close: float | None) -> dict[str, Any]:
    """A reference_grasps/*.yaml entry (model frame, mm) for a hand pose in the sim world."""
    T_obj_hand = inv_T(C) @ T_hand_sim
    R = T_obj_hand[:3, :3]
    tcp = T_obj_hand[:3, 3] + tcp_offset * R[:, 2]
    entry: dict[str, Any] = {
        "tcp_mm": [round(float(v), 2) for v in 1000.0 * tcp],
        "approach": [round(float(v), 4) for v in R[:, 2]],
        "closing": [round(float(v), 4) for v in R[:, 1]],
        "standoff_mm": round(1000.0 * standoff, 1), "lift_mm": round(1000.0 * lift, 1)}
    if close is not None:
        entry["close"] = float(close)
    return entry


def hull_surface(hulls: list[tuple[np.ndarray, np.ndarray]], C: np.ndarray,
                 n: int) -> tuple[np.ndarray, np.ndarray]:
    """Points and outward normals on the collision hulls (what MuJoCo collides), sim world,
    area-weighted over all parts (fixed seed); hull vertices included (the corners)."""
    meshes = [trimesh.Trimesh(v, f, process=False) for v, f in hulls]
    merged = trimesh.util.concatenate(meshes)
    pts, face = trimesh.sample.sample_surface(merged, n, seed=0)
    normals = merged.face_normals[face]
    verts = merged.vertices
    vn = merged.vertex_normals
    P = np.vstack([pts, verts])
    N = np.vstack([normals, vn])
    return P @ C[:3, :3].T + C[:3, 3], N @ C[:3, :3].T


# --- planning with the simulator ------------------------------------------------------------

@dataclass
class SynthesisResult:
    """The chosen grasp (or why there is none) and how it was chosen."""

    obj_id: int
    gripper: str
    entry: dict[str, Any] | None  # reference_grasps entry, None: infeasible
    infeasible: str | None
    n_candidates: int
    simulated: list[dict[str, Any]]
    plan_s: float
    rest_rpy_deg: list[float]
    chosen: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_json(data: dict[str, Any]) -> "SynthesisResult":
        return SynthesisResult(**data)


def synthesise(runner: Any, obj_id: int, s: SynthesisSettings = DEFAULT_SETTINGS,
               progress: Callable[[str], None] | None = None) -> SynthesisResult:
    """Plan a reference grasp of ``obj_id`` for ``runner``'s gripper (a TrialRunner):
    sample, filter and score geometrically, simulate the best few at zero error, probe the
    successes with PERTURBATIONS, pick the best."""
    from .objects import rest_rpy_deg

    t0 = time.perf_counter()
    say = progress or (lambda _msg: None)
    scene, _ = runner.scene(obj_id)
    obj = scene.obj
    C = obj.canonical_pose
    boxes = runner.open_hand_boxes(obj_id)
    points, normals = hull_surface(obj.hulls, C, s.surface_samples)
    com = (C @ np.append(obj.com, 1.0))[:3]
    cands = sample_candidates(runner.gripper, points, normals, com, boxes, s)
    say(f"{len(cands)} collision-free candidates")
    try:
        tried: list[dict[str, Any]] = []
        queue = [(c, None) for c in interleave_families(diverse(cands, s.max_simulated))]
        light = obj.mass < s.gentle_below_kg and runner.gripper == "underactuated"
        n_sims = 0
        while queue and n_sims < s.max_simulated:
            cand, close = queue.pop(0)
            ref = _ref(obj_id, runner.gripper, cand.T_hand, C, s, close)
            ok, stage = _trial(runner, obj_id, ref)
            n_sims += 1
            rec = {"family": cand.family, "score": round(cand.score, 4), "success": ok,
                   "fail_stage": stage, "close": close, "lever_mm": round(1000 * cand.lever_m, 1),
                   "entry": to_grasp_entry(cand.T_hand, C, boxes.tcp_offset, s.standoff_m, s.lift_m, close)}
            if runner.gripper == "parallel":
                rec["width_mm"] = round(1000 * cand.width_m, 1)
                rec["antipodal"] = round(cand.antipodal, 3)
            say(f"candidate {n_sims} ({cand.family}, score {cand.score:.2f}"
                + (f", close {close}" if close is not None else "") + "): "
                + ("ok" if ok else f"fails ({stage})"))
            tried.append(rec)
            if not ok and light and close is None and stage in ("slipped_on_lift", "dropped_during_hold"):
                queue.insert(0, (cand, s.gentle_close))  # the hand-made toys use a gentler pull
            if sum(r["success"] for r in tried) >= s.robust_candidates:
                break
        for rec in tried:
            if rec["success"]:
                ref = _ref_from_entry(obj_id, runner.gripper, rec["entry"], boxes.tcp_offset)
                passed = [name for name, off, rot in PERTURBATIONS
                          if _trial(runner, obj_id, ref, off, rot)[0]]
                rec["robustness"] = len(passed) / len(PERTURBATIONS)
                rec["perturbations_ok"] = passed
                say(f"robustness of a {rec['family']} grasp: {len(passed)}/{len(PERTURBATIONS)}")
    finally:
        runner.clear_reference_grasp(obj_id)  # the runner's own grasp again
    ranked = rank(tried)
    best = ranked[0] if ranked and ranked[0]["success"] else None
    infeasible = None
    if best is None:
        infeasible = (f"no synthesised grasp succeeds at zero error ({len(cands)} collision-free "
                      f"candidates, {len(tried)} simulated: "
                      + (", ".join(sorted({str(r['fail_stage']) for r in tried})) or "none fit the hand")
                      + ")")
    return SynthesisResult(obj_id=int(obj_id), gripper=runner.gripper,
                           entry=None if best is None else best["entry"], infeasible=infeasible,
                           n_candidates=len(cands), simulated=tried,
                           plan_s=round(time.perf_counter() - t0, 2), rest_rpy_deg=rest_rpy_deg(C),
                           chosen=best)


def _ref(obj_id: int, gripper: str, T_hand: np.ndarray, C: np.ndarray, s: SynthesisSettings,
         close: float | None) -> ReferenceGrasp:
    return ReferenceGrasp(obj_id=obj_id, gripper=gripper, T_obj_hand=inv_T(C) @ T_hand,
                          standoff=s.standoff_m, close_ctrl=close, lift=s.lift_m)


def _ref_from_entry(obj_id: int, gripper: str, entry: dict[str, Any], tcp_offset: float) -> ReferenceGrasp:
    from .plan import grasp_from_entry

    return grasp_from_entry(entry, obj_id, gripper, tcp_offset)


def _trial(runner: Any, obj_id: int, ref: ReferenceGrasp, offset: Any = (0, 0, 0),
           rotvec: Any = (0, 0, 0)) -> tuple[bool, str | None]:
    from .margins import estimate_for_hand_error

    runner.set_reference_grasp(ref)
    T_gt, T_est = estimate_for_hand_error(runner, obj_id, offset, rotvec)
    out = runner.run(obj_id, T_gt, T_est)
    return bool(out.success), out.fail_stage


# --- cache ----------------------------------------------------------------------------------

def cache_key(mesh_mm: trimesh.Trimesh, gripper: str, context: dict[str, Any],
              s: SynthesisSettings = DEFAULT_SETTINGS) -> str:
    """sha256 of the mesh bytes and everything the plan depends on (gripper, sim and object
    parameters, planner settings and version)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh_mm.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh_mm.faces, dtype=np.int64).tobytes())
    h.update(json.dumps({"gripper": gripper, "context": context, "settings": s.key(),
                         "version": PLANNER_VERSION}, sort_keys=True, default=str).encode())
    return h.hexdigest()


def load_cached(path: Path) -> SynthesisResult | None:
    try:
        return SynthesisResult.from_json(json.loads(path.read_text()))
    except (OSError, ValueError, TypeError):
        return None  # absent or unreadable: plan again


def save_cached(path: Path, result: SynthesisResult) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{time.monotonic_ns()}.tmp")
    tmp.write_text(json.dumps(result.to_json(), indent=1, default=float))
    tmp.replace(path)  # atomic: parallel workers never read a half-written file
