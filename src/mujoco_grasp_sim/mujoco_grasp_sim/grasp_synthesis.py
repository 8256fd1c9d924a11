"""Reference grasps synthesised from the mesh, for objects without a hand-made one.

The paper's reference grasps are hand-crafted (Sec. III-B); for any other object this plans
one as the grasp-synthesis datasets do (Dex-Net, ACRONYM: antipodal contacts sampled on the
surface, the hand turned about the closing axis, candidates simulated under perturbation),
all at the object's resting pose C and zero pose error:

1. Contacts (grasp_geometry.py): points on the collision solid (the convex parts MuJoCo
   collides), each cast inwards along its normal to where it leaves the solid; a pair is
   kept when the exit normal lies in the friction cone and the width fits the hand: the
   Franka Hand's stroke less a clearance on each side, or the tendon hand's aperture
   (handles, rims, necks and tubes are such cross-sections). The centroid with a few
   horizontal axes is added for the tendon hand (the envelope of the whole object).
2. Hands about each pair: the approach turned all the way round the closing axis
   (``rolls`` steps), at a few depths along it. Cheap filters, no simulation: the open hand's
   boxes (read from the compiled MuJoCo model) swept along the straight approach from the
   trial's start pose must meet neither the object nor the table; the Franka Hand's pads
   must close on an antipodal pair inside the cone (``pad_contacts``, re-centred between
   them); the tendon hand must hold part of the object between its fingers (``enclosed``).
3. A geometric probe: every hand is moved by each of the probe's perturbations (PROBE) and
   the same filters are asked again; the share that passes, the antipodal quality, pad
   coverage and gravity's lever arm make the score.
4. The best few, kept diverse and alternating the kinds of approach, are simulated at zero
   error with the real trial (a light object the tendon hand loses on the lift is retried
   with a gentler pull, as the hand-made grasps of the light toys do).
5. Robustness first: each success is simulated under PROBE (24 perturbations: 5 and 10 mm
   along each hand axis, 7 and 14 deg about each, both signs); a candidate stops as soon as
   it can no longer beat the best so far. While the best survives less than 75% of PROBE,
   more candidates are simulated and probed (a cell whose first grasps are fragile is where
   the search pays). The grasp that survives the most wins (ties: the score).

A cell without a grasp is ``infeasible`` with the measured reason: no antipodal pair fits
the hand, every candidate's open hand meets the table or the object, or every simulated
candidate fails at zero error (with the stages). Then the object's other stable resting
poses are tried the same way, and the reason says when one of them would allow a grasp.

The chosen grasp is given in the model frame (mm) exactly like a reference_grasps/*.yaml
entry.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import multiprocessing as mp
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import trimesh

from grasp_eval_core.se3 import inv_T

from . import grasp_geometry as geo
from .grasp_geometry import HandBoxes
from .plan import ReferenceGrasp, grasp_from_entry

__all__ = ["DEFAULT_SETTINGS", "HandBoxes", "PROBE", "SynthesisResult", "SynthesisSettings",
           "cache_key", "load_cached", "plan_objects", "save_cached", "synthesise", "to_grasp_entry"]

PLANNER_VERSION = 5  # part of the cache key: bump when the planner's choices change


def _probe() -> tuple[tuple[str, tuple[float, float, float], tuple[float, float, float]], ...]:
    """(name, offset m, rotvec rad) in hand axes about the grasp centre: 5 and 10 mm along
    each axis and 7 and 14 deg about each, both signs."""
    out = []
    for i, axis in enumerate("xyz"):
        for mm in (5, 10):
            for sign, tag in ((1, "+"), (-1, "-")):
                e = [0.0, 0.0, 0.0]
                e[i] = sign * mm / 1000.0
                out.append((f"offset {tag}{axis} {mm} mm", tuple(e), (0.0, 0.0, 0.0)))
    for i, axis in enumerate("xyz"):
        for deg in (7, 14):
            for sign, tag in ((1, "+"), (-1, "-")):
                r = [0.0, 0.0, 0.0]
                r[i] = sign * np.radians(deg)
                out.append((f"turn {tag}{axis} {deg} deg", (0.0, 0.0, 0.0), tuple(r)))
    return tuple(out)


PROBE = _probe()


@dataclass(frozen=True)
class SynthesisSettings:
    """How candidates are made and how many are simulated (the cost knobs)."""

    surface_samples: int = 3000  # points on the collision solid (fixed seed)
    friction_cone_deg: float = 35.0  # antipodal: exit normal within this of the closing line
    min_width_m: float = 0.003
    stroke_clearance_m: float = 0.0025  # parallel: each open pad clears the object by this
    enveloping_max_width_m: float = 0.085  # tendon hand: widest cross-section it closes on
    enveloping_cone_deg: float = 45.0  # the fingers wrap: a wider cone
    pairs: int = 90  # contact pairs kept, spread over the surface
    pair_spacing_m: float = 0.008  # ... centres this far apart unless their axes differ
    rolls: int = 12  # approach directions about each closing axis
    max_up: float = 0.26  # approach may point up by this much (z component; 15 deg)
    depths_parallel_m: tuple[float, ...] = (0.0, 0.006)  # pads moved this far further in
    depths_enveloping_m: tuple[float, ...] = (-0.012, 0.0, 0.012, 0.024, 0.036)
    # a hand that would touch the table is drawn back along its approach by up to this:
    # the pads then take a low contact with their lower part (the pad is 19 mm high), the
    # tendon hand's fingertips rest over the table and sweep under the object as they close
    table_back_parallel_m: float = 0.012
    table_back_enveloping_m: float = 0.04
    centroid_axes: int = 8  # tendon hand: horizontal closing axes through the centroid
    table_clearance_m: float = 0.002  # lowest box corner above the table at the grasp ...
    table_back_to_m: float = 0.004  # ... drawn back to this when it would be lower
    # hands coming down are also placed with their lowest corner this high over the table
    # (low objects: the pads' lower edge on a thin object's side, the fingertips sweeping
    # in from just over the table), when that keeps the grasp centre within
    # tip_reach_m of the contact pair's centre along the approach
    tip_heights_m: tuple[float, ...] = (0.0025, 0.005, 0.009)
    tip_reach_m: float = 0.04
    enclosed_min_points: int = 12  # tendon hand: object points between the fingers ...
    enclosed_depth_m: float = 0.005  # ... at least this short of the fingertips
    wrap_min_m: float = 0.004  # ... whose tips reach this far beyond its widest section
    geometric_probe_max: int = 160  # candidates given the geometric probe
    max_simulated: int = 12  # zero-error trials at most ...
    max_simulated_none_yet: int = 20  # ... or this many while none has succeeded
    probe_candidates: int = 3  # successes simulated under PROBE at most ...
    probe_good: int = 18  # ... once one survives this many of PROBE (75%); until then
    probe_candidates_weak: int = 8  # ... this many, among at most
    max_simulated_weak: int = 24  # ... this many zero-error trials (measured on ycb_extra:
    # the weak cells' 4th-8th successes were the more robust in 7 of 11); 0 for both: no
    # more search than the budgets above
    probe_enough: int = 19  # a candidate surviving this many of PROBE ends the search
    standoff_m: float = 0.06  # as every hand-made grasp
    lift_m: float = 0.10
    gentle_close: float = 0.3  # tendon hand: retry command for light objects
    gentle_below_kg: float = 0.2
    other_poses: int = 3  # infeasible: other stable resting poses tried
    other_pose_min_share: float = 0.03  # ... those with at least this share of the drops

    def key(self) -> dict[str, Any]:
        return asdict(self)


DEFAULT_SETTINGS = SynthesisSettings()
# plan-grasps --quick: a grasp that works, not the most robust one: at most 4 candidates
# simulated, and only the first success probed (in full)
QUICK_SETTINGS = SynthesisSettings(max_simulated=4, probe_candidates=1, max_simulated_weak=0,
                                   probe_candidates_weak=0)


# --- candidates -----------------------------------------------------------------------------

@dataclass
class Candidate:
    """One collision-free grasp candidate in the sim world (hand pose = flange, as plan.py)."""

    family: str  # "top", "tilted" or "side": how steeply the hand comes down
    T_hand: np.ndarray  # sim-from-hand at the grasp
    score: float = 0.0
    geometric_probe: float = 0.0  # share of PROBE that passes the geometric filters
    geometric_fails: tuple[int, ...] = ()  # indices into PROBE that do not
    width_m: float = float("nan")  # parallel: object width between the pads
    antipodal: float = float("nan")  # parallel: worst normal alignment (cosine)
    coverage: float = float("nan")  # parallel: share of the pad height on the object
    lever_m: float = float("nan")  # gravity's lever arm about the grasp
    wrap_m: float = float("nan")  # tendon hand: fingertips beyond the object's widest section

    @property
    def approach(self) -> np.ndarray:
        return self.T_hand[:3, 2]

    @property
    def closing(self) -> np.ndarray:
        return self.T_hand[:3, 1]


def family_of(approach_z: float) -> str:
    return "top" if approach_z < -0.8 else ("side" if approach_z > -0.35 else "tilted")


@dataclass
class Geometry:
    """What the geometric stages of one (object, gripper, resting pose) found."""

    candidates: list[Candidate]  # collision-free, probed geometrically, best first
    n_pairs: int  # antipodal pairs (or cross-sections) that fit the hand
    n_poses: int  # hand poses tried about them
    n_table: int  # rejected: the open hand meets the table
    n_object: int  # rejected: the open hand meets the object on its approach
    n_contact: int  # rejected: nothing between the pads / fingers, or not antipodal
    max_width_m: float
    seconds: float


@dataclass(frozen=True)
class _Filter:
    """The geometric tests of a hand pose, shared by the candidates and their probe."""

    gripper: str
    points: np.ndarray  # collision points on the solid (surface samples and hull vertices)
    normals: np.ndarray | None  # outward normals of ``points`` (surface samples only)
    n_surface: int  # the first n_surface points have normals
    sweep: HandBoxes  # boxes tested along the approach (1 mm of slack)
    open_pads: HandBoxes  # parallel: boxes whose pads are the open stroke less the clearance
    boxes: HandBoxes
    travel: float  # start pose to grasp, along the approach
    table_clearance: float
    cone_deg: float
    enclosed_min: int
    enclosed_depth: float
    wrap_min: float

    def clear(self, T: np.ndarray, table_clearance: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(table ok, object ok) per pose."""
        tc = self.table_clearance if table_clearance is None else table_clearance
        table_ok = geo.table_gap(T, self.boxes, self.travel) >= tc
        obj_ok = np.zeros(len(T), dtype=bool)
        idx = np.flatnonzero(table_ok)
        if len(idx):
            obj_ok[idx] = ~geo.swept_hits(self.points, T[idx], self.sweep, self.travel)
        return table_ok, obj_ok

    def contact(self, T: np.ndarray) -> dict[str, float] | None:
        """Parallel: the pads' contact pair (None: nothing or not antipodal); tendon hand:
        {"enclosed": n, "wrap": m} when enough of the object lies between the fingers and
        the fingertips reach far enough past its widest section, else None."""
        R, t = T[:3, :3], T[:3, 3]
        pts_h = (self.points[:self.n_surface] - t) @ R
        if self.gripper == "parallel":
            pc = geo.pad_contacts(pts_h, self.normals @ R, self.open_pads, self.cone_deg)
            return pc if pc is not None and pc["in_cone"] else None
        n, wrap = geo.enclosed(pts_h, self.boxes, self.enclosed_depth)
        ok = n >= self.enclosed_min and wrap >= self.wrap_min
        return {"enclosed": float(n), "wrap": wrap} if ok else None


def lever_arm(T_hand: np.ndarray, com: np.ndarray, tcp_offset: float, gripper: str) -> float:
    """Gravity's lever about the grasp: for a pinch, the centroid's horizontal distance from
    the closing axis through the grasp centre (the pads resist that turn only by torsional
    friction); for an envelope, its distance from the grasp centre."""
    tcp = T_hand[:3, 3] + tcp_offset * T_hand[:3, 2]
    r = com - tcp
    if gripper != "parallel":
        return float(np.linalg.norm(r))
    axis = T_hand[:3, 1]
    r_perp = r - axis * (r @ axis)
    return float(np.linalg.norm(r_perp[:2]))


def geometric_score(c: Candidate, gripper: str) -> float:
    """Higher is better; unitless. The geometric probe (one perturbation in 24 is worth
    0.125), less the lever arm per 5 cm; then, pinch: antipodal quality and pad coverage;
    envelope: how far the fingertips reach beyond the object's widest section, per cm up to
    3 cm (measured: fingers that close just under it lose small objects, those that sweep
    in from near the table cradle them)."""
    base = 3.0 * c.geometric_probe - c.lever_m / 0.05
    if gripper == "parallel":
        return float(base + 0.5 * c.antipodal + 0.3 * c.coverage)
    return float(base + min(c.wrap_m, 0.03) / 0.01)


def _perturbation_matrices(tcp_offset: float) -> np.ndarray:
    """(len(PROBE), 4, 4): the hand-frame motion of each perturbation (T @ D)."""
    eye = np.eye(4)[None]
    return np.stack([geo.perturbed(eye, tcp_offset, np.array(off), np.array(rot))[0]
                     for _, off, rot in PROBE])


def candidate_geometry(gripper: str, solid: geo.Solid, com: np.ndarray, boxes: HandBoxes,
                       s: SynthesisSettings, travel: float) -> Geometry:
    """Steps 1-3 for one resting pose: candidates that pass every geometric filter, probed
    geometrically and scored, best first (sim world)."""
    t0 = time.perf_counter()
    points, normals = solid.surface(s.surface_samples)
    coll = np.vstack([points, solid.all_vertices])
    parallel = gripper == "parallel"
    if parallel:
        y_in = float(np.min(np.abs(boxes.centers[boxes.pad, 1]) - boxes.halves[boxes.pad, 1]))
        max_width = 2.0 * (y_in - s.stroke_clearance_m)
        open_pads = boxes.inflated(s.stroke_clearance_m - 0.001)
        cone = s.friction_cone_deg
    else:
        max_width, open_pads, cone = s.enveloping_max_width_m, boxes, s.enveloping_cone_deg
    filt = _Filter(gripper, coll, normals, len(points), boxes.inflated(0.001), open_pads, boxes,
                   travel, s.table_clearance_m, cone, s.enclosed_min_points, s.enclosed_depth_m,
                   s.wrap_min_m)
    pairs = geo.antipodal_pairs(solid, points, normals, s.min_width_m, max_width, cone)
    n_pairs = len(pairs)
    # level closing axes first (a hand from above closes level), then the rest
    pairs = geo.spread_pairs(pairs, s.pairs, com, s.pair_spacing_m, 20.0,
                             quality=pairs.cos_q - 0.3 * np.abs(pairs.axis[:, 2]))
    centres, axes = pairs.centre, pairs.axis
    # a slanted pair's level axis through its centre too: a round section (tube, rod,
    # ring) is pinched level from above; the pad or finger test says whether it holds
    slanted = (np.abs(axes[:, 2]) > 0.15) & (np.abs(axes[:, 2]) < 0.95)
    level = axes[slanted] * [1.0, 1.0, 0.0]
    axes = np.vstack([axes, level / np.linalg.norm(level, axis=1, keepdims=True)])
    centres = np.vstack([centres, centres[slanted]])
    if not parallel:  # the envelope of the whole object: centroid, horizontal axes
        phi = np.pi * np.arange(s.centroid_axes) / s.centroid_axes
        axes = np.vstack([axes, np.column_stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)])])
        centres = np.vstack([centres, np.repeat(com[None], s.centroid_axes, axis=0)])
        # the thumb sits on -y, the pair of fingers on +y: both ways round
        axes = np.vstack([axes, -axes])
        centres = np.vstack([centres, centres])
    if len(axes) == 0:
        return Geometry([], 0, 0, 0, 0, 0, max_width, time.perf_counter() - t0)
    R, owner = geo.frames_about(axes, s.rolls, s.max_up)
    depths = s.depths_parallel_m if parallel else s.depths_enveloping_m
    T = np.concatenate([geo.make_poses(R, centres[owner] + d * R[:, :, 2], boxes.tcp_offset)
                        for d in depths])
    T = geo.back_off_table(T, boxes, travel, s.table_back_to_m,
                           s.table_back_parallel_m if parallel else s.table_back_enveloping_m)
    T0 = geo.make_poses(R, centres[owner], boxes.tcp_offset)
    T = np.concatenate([T] + [geo.at_table_height(T0, boxes, h, s.tip_reach_m) for h in s.tip_heights_m])
    table_ok, obj_ok = filt.clear(T)
    n_table = int(np.count_nonzero(~table_ok))
    n_object = int(np.count_nonzero(table_ok & ~obj_ok))
    cands: list[Candidate] = []
    n_contact = 0
    for Tk in T[obj_ok]:
        c = _make_candidate(filt, Tk, com, boxes, parallel)
        if c is None:
            n_contact += 1
        else:
            cands.append(c)
    for c in cands:  # a preliminary order (lever, quality) for who gets the geometric probe
        c.score = geometric_score(c, gripper)
    cands.sort(key=lambda c: -c.score)
    cands = diverse(cands, s.geometric_probe_max, min_turn_deg=10.0, min_shift_m=0.004, min_depth_m=0.002)
    _probe_geometrically(filt, cands, boxes.tcp_offset)
    for c in cands:
        c.score = geometric_score(c, gripper)
    cands.sort(key=lambda c: -c.score)
    return Geometry(cands, n_pairs, len(T), n_table, n_object, n_contact, max_width,
                    time.perf_counter() - t0)


def _make_candidate(filt: _Filter, T: np.ndarray, com: np.ndarray, boxes: HandBoxes,
                    parallel: bool) -> Candidate | None:
    pc = filt.contact(T)
    if pc is None:
        return None
    if parallel and abs(pc["center_y"]) > 0.001:  # centre the pads on what they close on
        T = T.copy()
        T[:3, 3] += pc["center_y"] * T[:3, 1]
        table_ok, obj_ok = filt.clear(T[None])
        pc = filt.contact(T) if table_ok[0] and obj_ok[0] else None
        if pc is None or abs(pc["center_y"]) > 0.003:
            return None
    c = Candidate(family_of(float(T[2, 2])), T, lever_m=lever_arm(T, com, boxes.tcp_offset,
                                                                   filt.gripper))
    if parallel:
        c.width_m, c.antipodal, c.coverage = pc["width"], pc["antipodal"], pc["coverage"]
    else:
        c.wrap_m = pc["wrap"]
    return c


def _probe_geometrically(filt: _Filter, cands: list[Candidate], tcp_offset: float) -> None:
    """Each candidate's share of PROBE whose perturbed hand still passes the filters (the
    table only has to be cleared, not by the planning clearance: the probe's deeper hands
    may graze it, as the trial allows)."""
    if not cands:
        return
    D = _perturbation_matrices(tcp_offset)
    T = np.einsum("kij,pjl->kpil", np.stack([c.T_hand for c in cands]), D).reshape(-1, 4, 4)
    table_ok, obj_ok = filt.clear(T, table_clearance=0.0)
    ok = table_ok & obj_ok
    for i in np.flatnonzero(ok):
        ok[i] = filt.contact(T[i]) is not None
    ok = ok.reshape(len(cands), len(PROBE))
    for c, row in zip(cands, ok):
        c.geometric_probe = float(row.mean())
        c.geometric_fails = tuple(int(i) for i in np.flatnonzero(~row))


def diverse(cands: list[Candidate], n: int, min_turn_deg: float = 20.0,
            min_shift_m: float = 0.015, min_depth_m: float | None = None) -> list[Candidate]:
    """The best ``n`` candidates, skipping any too close to one already taken: approach and
    closing within ``min_turn_deg`` and the position within ``min_shift_m`` across the
    approach and ``min_depth_m`` (default: the same) along it (the same hand a little deeper
    is another candidate: a low object's outcome turns on millimetres of depth)."""
    taken: list[Candidate] = []
    cos_min = np.cos(np.radians(min_turn_deg))
    depth_min = min_shift_m if min_depth_m is None else min_depth_m
    for c in cands:
        def near(t: Candidate) -> bool:
            if not (c.approach @ t.approach > cos_min and abs(c.closing @ t.closing) > cos_min):
                return False
            d = c.T_hand[:3, 3] - t.T_hand[:3, 3]
            along = float(d @ t.approach)
            return abs(along) < depth_min and float(np.linalg.norm(d - along * t.approach)) < min_shift_m
        if not any(near(t) for t in taken):
            taken.append(c)
        if len(taken) == n:
            break
    return taken


def interleave_families(cands: list[Candidate]) -> list[Candidate]:
    """Best first, but alternating the kinds of approach, so that one failing kind of grasp
    (the same side grasp at four symmetric azimuths) cannot use up the simulation budget."""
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
    """Simulated candidates, best first: zero-error success, then the share of PROBE that
    succeeds, then the geometric score."""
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
    geometry: dict[str, Any] = field(default_factory=dict)  # counts of the geometric stages
    n_trials: int = 0  # every simulated trial (zero error and probe)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_json(data: dict[str, Any]) -> "SynthesisResult":
        return SynthesisResult(**data)


def synthesise(runner: Any, obj_id: int, s: SynthesisSettings = DEFAULT_SETTINGS,
               progress: Callable[[str], None] | None = None) -> SynthesisResult:
    """Plan a reference grasp of ``obj_id`` for ``runner``'s gripper (a TrialRunner)."""
    from .objects import rest_rpy_deg

    t0 = time.perf_counter()
    say = progress or (lambda _msg: None)
    scene, _ = runner.scene(obj_id)
    C = scene.obj.canonical_pose
    found = _plan_at_rest(runner, obj_id, s, say)
    best, tried, geom, n_trials = found
    infeasible = None
    if best is None:
        infeasible = _why_not(runner.gripper, geom, tried)
        other = _other_poses(runner, obj_id, s, say)
        if other:
            infeasible += f"; {other}"
    return SynthesisResult(
        obj_id=int(obj_id), gripper=runner.gripper, entry=None if best is None else best["entry"],
        infeasible=infeasible, n_candidates=len(geom.candidates), simulated=tried,
        plan_s=round(time.perf_counter() - t0, 2), rest_rpy_deg=rest_rpy_deg(C), chosen=best,
        geometry=_geometry_counts(geom), n_trials=n_trials)


def _geometry_counts(g: Geometry) -> dict[str, Any]:
    return {"pairs": g.n_pairs, "poses": g.n_poses, "table": g.n_table, "object": g.n_object,
            "contact": g.n_contact, "candidates": len(g.candidates),
            "max_width_mm": round(1000 * g.max_width_m, 1), "seconds": round(g.seconds, 2)}


def _why_not(gripper: str, g: Geometry, tried: list[dict[str, Any]]) -> str:
    """The measured reason a cell has no grasp."""
    width = f"{1000 * g.max_width_m:.0f} mm"
    if g.n_pairs == 0:
        return (f"no antipodal pair fits the stroke ({width} with clearance)" if gripper == "parallel"
                else f"no cross-section fits the hand's aperture ({width})")
    if not g.candidates and g.n_table + g.n_object == g.n_poses:
        return (f"every candidate collides: the open hand meets the table in {g.n_table} and "
                f"the object in {g.n_object} of {g.n_poses} hand poses about {g.n_pairs} "
                "contact pairs")
    if not g.candidates:
        what = "no antipodal pair between the pads" if gripper == "parallel" else \
            "too little of the object between the fingers"
        return (f"no collision-free candidate closes on the object: {g.n_table} hand poses meet "
                f"the table, {g.n_object} the object, {g.n_contact} have {what} "
                f"(of {g.n_poses} about {g.n_pairs} contact pairs)")
    stages = Counter(str(r["fail_stage"]) for r in tried)
    return (f"every simulated candidate fails at zero error ({len(tried)} simulated of "
            f"{len(g.candidates)} collision-free: "
            + ", ".join(f"{n} {st}" for st, n in sorted(stages.items())) + ")")


def simulation_budget(s: SynthesisSettings, probed: int, best_n: int) -> tuple[int, int]:
    """(zero-error trials, successes probed) the search may spend so far, given how many
    successes were probed and how many of PROBE the best survived: the least once one
    survives ``probe_good``, more while the best is weak, and the none-yet budget of
    zero-error trials while nothing has succeeded."""
    if probed and best_n >= s.probe_good:
        return s.max_simulated, s.probe_candidates
    probes = max(s.probe_candidates, s.probe_candidates_weak)
    if probed:
        return max(s.max_simulated, s.max_simulated_weak), probes
    return max(s.max_simulated, s.max_simulated_none_yet), probes


def simulation_order(cands: list[Candidate], s: SynthesisSettings) -> list[Candidate]:
    """The candidates to simulate, in order: the best, kept diverse and alternating the
    kinds of approach; the weak budget's extra ones after all the others, so that a cell
    whose best grasp is robust early is searched in the same order whatever that budget."""
    n_first = max(s.max_simulated, s.max_simulated_none_yet)
    picks = diverse(cands, max(n_first, s.max_simulated_weak), min_depth_m=0.002)
    return interleave_families(picks[:n_first]) + interleave_families(picks[n_first:])


def _plan_at_rest(runner: Any, obj_id: int, s: SynthesisSettings, say: Callable[[str], None]
                  ) -> tuple[dict[str, Any] | None, list[dict[str, Any]], Geometry, int]:
    """Steps 1-5 at the runner's resting pose: (best or None, simulated records, geometry,
    number of trials)."""
    scene, _ = runner.scene(obj_id)
    obj = scene.obj
    C = obj.canonical_pose
    boxes = runner.open_hand_boxes(obj_id)
    tr = runner.sim.trial
    travel = s.standoff_m + float(tr.stage0_clearance_m)
    solid = geo.Solid.from_hulls(obj.hulls, C)
    com = (C @ np.append(obj.com, 1.0))[:3]
    geom = candidate_geometry(runner.gripper, solid, com, boxes, s, travel)
    say(f"{geom.n_pairs} contact pairs, {len(geom.candidates)} collision-free candidates of "
        f"{geom.n_poses} hand poses ({geom.seconds:.1f} s)")
    light = obj.mass < s.gentle_below_kg and runner.gripper == "underactuated"
    queue: list[tuple[Candidate, float | None]] = [(c, None) for c in simulation_order(geom.candidates, s)]
    tried: list[dict[str, Any]] = []
    n_trials, best_n, probed = 0, -1, 0
    best_fails: list[int] = []
    # best first: a zero-error trial, and a success straight into the probe; until one
    # survives probe_enough perturbations or the budgets are spent
    while queue and best_n < s.probe_enough and len(tried) < simulation_budget(s, probed, best_n)[0]:
        cand, close = queue.pop(0)
        entry = to_grasp_entry(cand.T_hand, C, boxes.tcp_offset, s.standoff_m, s.lift_m, close)
        ref = _ref_from_entry(obj_id, runner.gripper, entry, boxes.tcp_offset)
        ok, stage = _trial(runner, obj_id, ref)
        n_trials += 1
        rec = {"family": cand.family, "score": round(cand.score, 4), "success": ok,
               "fail_stage": stage, "close": close, "lever_mm": round(1000 * cand.lever_m, 1),
               "geometric_probe": round(cand.geometric_probe, 3), "entry": entry}
        if runner.gripper == "parallel":
            rec["width_mm"] = round(1000 * cand.width_m, 1)
            rec["antipodal"] = round(cand.antipodal, 3)
        tried.append(rec)
        say(f"candidate {len(tried)} ({cand.family}, score {cand.score:.2f}, geometric probe "
            f"{cand.geometric_probe:.0%}" + (f", close {close}" if close is not None else "") + "): "
            + ("ok" if ok else f"fails ({stage})"))
        if not ok:
            if light and close is None and stage in ("slipped_on_lift", "dropped_during_hold"):
                queue.insert(0, (cand, s.gentle_close))  # the hand-made toys use a gentler pull
            continue
        if probed >= simulation_budget(s, probed, best_n)[1]:
            break  # a success that is not probed (another resting pose is only asked if any)
        passed, n = _simulated_probe(runner, obj_id, ref, cand, best_n, best_fails)
        n_trials += n
        probed += 1
        if len(passed) > best_n:
            best_fails = [i for i, (name, _, _) in enumerate(PROBE) if name not in passed]
        rec["perturbations_ok"] = passed
        rec["probe_trials"] = n
        rec["robustness"] = len(passed) / len(PROBE)
        say(f"probe: {len(passed)}/{len(PROBE)}"
            + ("" if n == len(PROBE) else f" after {n} trials (cannot beat {best_n}: stopped)"))
        best_n = max(best_n, len(passed))
    ranked = rank(tried)
    best = ranked[0] if ranked and ranked[0]["success"] and "robustness" in ranked[0] else None
    return best, tried, geom, n_trials


def _simulated_probe(runner: Any, obj_id: int, ref: ReferenceGrasp, cand: Candidate,
                     beat: int, first: Sequence[int] = ()) -> tuple[list[str], int]:
    """The names of PROBE's perturbations that succeed, and how many trials ran. ``first``
    (the perturbations the best so far failed) run first, then those the geometric probe
    expects to fail, then the rest; the probe stops once the candidate cannot beat ``beat``
    successes (its result is then a lower bound that loses anyway)."""
    order = list(dict.fromkeys([*first, *cand.geometric_fails, *range(len(PROBE))]))
    passed: list[str] = []
    failed = 0
    n = 0
    for i in order:
        name, off, rot = PROBE[i]
        n += 1
        if _trial(runner, obj_id, ref, off, rot)[0]:
            passed.append(name)
        else:
            failed += 1
            if len(PROBE) - failed <= beat:
                break
    return [p for p, _, _ in PROBE if p in passed], n


def _other_poses(runner: Any, obj_id: int, s: SynthesisSettings, say: Callable[[str], None]) -> str:
    """For a cell without a grasp: would another stable resting pose allow one? Tries the
    next most probable poses (geometry, then up to a few zero-error trials each)."""
    from .objects import rest_rpy_deg, stable_rest_rotations

    if s.other_poses <= 0:
        return ""
    obj = runner.object_model(obj_id)
    parts = np.vstack([v for v, _ in obj.hulls])
    poses = stable_rest_rotations(parts, obj.com)
    current = obj.canonical_pose[:3, :3]
    tried = 0
    for R, share in poses:
        if share < s.other_pose_min_share or tried >= s.other_poses:
            break
        down_now = current.T @ [0.0, 0.0, -1.0]
        if float((R.T @ [0.0, 0.0, -1.0]) @ down_now) > 0.97:
            continue  # the pose it rests in already
        tried += 1
        rpy = [round(float(a), 2) for a in rest_rpy_deg(np.block([[R, np.zeros((3, 1))], [np.zeros((1, 3)), 1.0]]))]
        alt = runner.with_object_override(obj_id, {"canonical_rpy_deg": rpy})
        best, tried_alt, geom, _ = _plan_at_rest(alt, obj_id, SynthesisSettings(
            **{**s.key(), "probe_candidates": 0, "probe_candidates_weak": 0, "max_simulated": 3,
               "max_simulated_weak": 0, "max_simulated_none_yet": 4}),
            lambda m: None)
        ok = [r for r in tried_alt if r["success"]]
        say(f"resting on another side (rest [{', '.join(f'{a:.0f}' for a in rpy)}], {share:.0%} of "
            f"drops): {len(geom.candidates)} candidates, "
            + (f"a {ok[0]['family']} grasp succeeds at zero error" if ok else "none succeeds"))
        if ok:
            return (f"resting on another side (canonical_rpy_deg [{', '.join(f'{a:g}' for a in rpy)}], "
                    f"{share:.0%} of drops) a {ok[0]['family']} grasp succeeds at zero error")
    return ""


def _ref_from_entry(obj_id: int, gripper: str, entry: dict[str, Any], tcp_offset: float) -> ReferenceGrasp:
    return grasp_from_entry(entry, obj_id, gripper, tcp_offset)


def _trial(runner: Any, obj_id: int, ref: ReferenceGrasp, offset: Any = (0, 0, 0),
           rotvec: Any = (0, 0, 0)) -> tuple[bool, str | None]:
    from .margins import estimate_for_hand_error

    T_gt, T_est = estimate_for_hand_error(runner, ref, offset, rotvec)
    out = runner.run(ref, T_gt, T_est)
    return bool(out.success), out.fail_stage


# --- many objects, in processes -------------------------------------------------------------

@contextlib.contextmanager
def plan_objects(dataset_dir: Path | str, objects: Sequence[tuple[int, Sequence[str]]], jobs: int,
                 fresh: bool = False, synthesis: SynthesisSettings = DEFAULT_SETTINGS
                 ) -> Iterator[Iterator[dict[str, Any]]]:
    """Plan (object, grippers) tasks in ``jobs`` spawned processes (inline for one), one
    object per task: its collision parts (CoACD, when not cached), then its cells with the
    planner's ``synthesis`` settings, each from the cache unless ``fresh``. Yields an
    iterator of per-object results in task order: {"obj_id", "cells": [(gripper,
    SynthesisResult JSON, from the cache?, seconds)], "coacd_s": seconds or None, "error":
    one line naming the object and its file or None}.
    Progress lines go to stderr as the work happens."""
    tasks = [(str(dataset_dir), int(o), tuple(gs), bool(fresh), synthesis) for o, gs in objects]
    if jobs > 1 and len(tasks) > 1:
        pool = ProcessPoolExecutor(min(jobs, len(tasks)), mp_context=mp.get_context("spawn"))
        try:
            yield pool.map(_plan_object, tasks)
        finally:
            pool.shutdown(cancel_futures=True)
    else:
        yield map(_plan_object, tasks)


# per process, by (dataset folder, gripper, settings): (TrialRunner, GraspSource); scenes
# built once
_RUNNERS: dict[tuple[str, str, SynthesisSettings], Any] = {}


def _plan_object(task: tuple[str, int, tuple[str, ...], bool, SynthesisSettings]) -> dict[str, Any]:
    """One task of plan_objects (an InputError becomes the line naming the object and its
    file, so that it crosses the process boundary)."""
    import sys

    from grasp_eval_core.bop import BopDataset
    from grasp_eval_core.errors import InputError, one_line_warnings

    from .grasp_source import GraspSourceSettings, runner_and_grasps
    from .trial import TrialSettings

    dataset_dir, obj, grippers, fresh, synthesis = task
    one_line_warnings()
    out: dict[str, Any] = {"obj_id": obj, "cells": [], "coacd_s": None, "error": None}
    runner = None
    try:
        for g in grippers:
            key = (dataset_dir, g, synthesis)
            if key not in _RUNNERS:
                _RUNNERS[key] = runner_and_grasps(BopDataset(Path(dataset_dir), models_only=True), g,
                                                  TrialSettings(), GraspSourceSettings(synthesis=synthesis))
            runner, grasps = _RUNNERS[key]
            if out["coacd_s"] is None and not runner.collision_parts_cached(obj):
                t0 = time.monotonic()
                n = len(runner.object_model(obj).hulls)
                out["coacd_s"] = time.monotonic() - t0
                print(f"  object {obj}: {n} convex parts (CoACD) in {out['coacd_s']:.0f} s",
                      file=sys.stderr, flush=True)
            t0 = time.monotonic()
            path = grasps.cache_path(obj)
            cached = not fresh and path.is_file()
            res = grasps.synthesise(
                obj, progress=lambda msg, g=g: print(f"  object {obj} {g}: {msg}", file=sys.stderr,
                                                     flush=True),
                use_cache=not fresh, path=path)
            out["cells"].append((g, res.to_json(), cached, time.monotonic() - t0))
    except InputError as exc:
        problem = exc.problem if exc.problem.startswith(f"object {obj}") else f"object {obj}: {exc.problem}"
        source = exc.source
        if source is None and runner is not None:
            try:
                source = str(runner.dataset.model_path(obj))
            except InputError:
                source = str(runner.dataset.root)
        out["error"] = f"{source}: {problem}" if source else problem
    return out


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


def load_cached(path: Any) -> SynthesisResult | None:
    try:
        return SynthesisResult.from_json(json.loads(path.read_text()))
    except (OSError, ValueError, TypeError):
        return None  # absent, unreadable or of an older layout: plan again


def save_cached(path: Any, result: SynthesisResult) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{time.monotonic_ns()}.tmp")
    tmp.write_text(json.dumps(result.to_json(), indent=1, default=float))
    tmp.replace(path)  # atomic: parallel workers never read a half-written file
