"""Grasp geometry without a simulator: what grasp_synthesis.py decides with.

- ``Solid``: the object as MuJoCo collides it, the union of its convex parts, each part a
  set of half-spaces; rays through it (``exit_along``) and points on its outer surface
  (``surface``).
- ``antipodal_pairs``: contact pairs as the grasp-synthesis datasets sample them (Dex-Net,
  ACRONYM): from a surface point, the closing line cast inwards along the normal to where it
  leaves the solid; a pair is kept when the exit normal lies inside the friction cone about
  the line and the width fits the hand.
- ``frames_about``: hand rotations with a given closing axis, the approach turned all the
  way round it.
- ``HandBoxes`` and ``swept_hits``: the open hand's collision boxes swept along the approach
  from the trial's start pose to the grasp, against points on the solid; ``table_gap``: how
  far the lowest box corner stays above the table.
- ``pad_contacts``: the contact pair a parallel gripper's pads actually close on.

Frames: sim world {S} (table z = 0), hand {H} (origin at the flange, +z the approach, the
fingers closing along y, x = y cross z), as plan.py. Everything in metres.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)


# --- the solid ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Solid:
    """Union of convex parts, sim world. Part k is {x : A_k x <= b_k} (outward unit normals)."""

    vertices: tuple[np.ndarray, ...]  # per part (n_k, 3)
    faces: tuple[np.ndarray, ...]  # per part (f_k, 3), hull triangles
    A: tuple[np.ndarray, ...]  # per part (h_k, 3)
    b: tuple[np.ndarray, ...]  # per part (h_k,)

    @staticmethod
    def from_hulls(hulls: list[tuple[np.ndarray, np.ndarray]], C: np.ndarray,
                   max_faces: int = 256) -> "Solid":
        """The collision parts (model frame, m) placed by C = sim-from-model. A part with
        more than ``max_faces`` hull faces (a convex mesh is simulated as its full hull:
        thousands) is planned on the hull of a grid subsample of its vertices, which lies
        within a grid cell (a few per cent of its size) of it."""
        verts, faces, A, b = [], [], [], []
        for v, _ in hulls:
            w = np.asarray(v, float) @ C[:3, :3].T + C[:3, 3]
            hull = ConvexHull(w)
            cells = 24
            while len(hull.equations) > max_faces and cells >= 4:
                w = _grid_subsample(w[hull.vertices], cells)
                hull = ConvexHull(w)
                cells = int(cells * 0.75)
            verts.append(w[hull.vertices])
            faces.append(np.searchsorted(hull.vertices, hull.simplices)
                         if np.all(np.diff(hull.vertices) > 0) else _reindex(hull))
            eq = hull.equations  # n . x + d <= 0 inside
            A.append(eq[:, :3])
            b.append(-eq[:, 3])
        return Solid(tuple(verts), tuple(faces), tuple(A), tuple(b))

    @property
    def all_vertices(self) -> np.ndarray:
        return np.vstack(self.vertices)

    def depth(self, points: np.ndarray) -> np.ndarray:
        """(K, N): per part, the largest signed plane distance (<= 0 inside the part)."""
        return np.stack([(points @ A.T - b).max(axis=1) for A, b in zip(self.A, self.b)])

    def inside(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(N,) points deeper than ``margin`` inside some part."""
        return np.any(self.depth(points) < -margin, axis=0)

    def surface(self, n: int, seed: int = 0, lift: float = 5e-4) -> tuple[np.ndarray, np.ndarray]:
        """Points on the union's outer surface and their outward normals: samples on every
        part's hull (area-weighted, fixed seed), less those that are not outer surface, found
        by lifting each ``lift`` off along its normal: a face where parts overlap or touch
        lifts into the neighbouring part."""
        meshes = [trimesh.Trimesh(v, f, process=False) for v, f in zip(self.vertices, self.faces)]
        pts, normals = [], []
        areas = np.array([m.area for m in meshes])
        counts = np.maximum(8, np.round(n * areas / max(areas.sum(), 1e-12)).astype(int))
        for k, (m, c) in enumerate(zip(meshes, counts)):
            p, f = trimesh.sample.sample_surface(m, int(c), seed=seed + k)
            nrm = m.face_normals[f]
            centre = m.vertices.mean(axis=0)  # hull faces may be wound either way
            flip = np.einsum("ij,ij->i", nrm, p - centre) < 0
            nrm[flip] *= -1.0
            pts.append(p)
            normals.append(nrm)
        P, N = np.vstack(pts), np.vstack(normals)
        keep = ~self.inside(P + lift * N)
        return P[keep], N[keep]

    def exit_along(self, origins: np.ndarray, dirs: np.ndarray,
                   bridge: float = 5e-4) -> tuple[np.ndarray, np.ndarray]:
        """For rays starting inside the solid: how far each runs before it leaves the union
        (parts whose intervals overlap or come within ``bridge`` of each other count as one
        piece), and the outward normal where it leaves. A ray that starts outside every part
        gets distance 0."""
        n = len(origins)
        K = len(self.A)
        t_in = np.full((K, n), np.inf)
        t_out = np.full((K, n), -np.inf)
        n_out = np.zeros((K, n, 3))
        for k, (A, b) in enumerate(zip(self.A, self.b)):
            num = b[None, :] - origins @ A.T  # >= 0: inside that plane
            den = dirs @ A.T
            with np.errstate(divide="ignore", invalid="ignore"):
                t = num / den
            lower = np.where(den < 0, t, -np.inf).max(axis=1)
            t[den <= 0] = np.inf
            face = np.argmin(t, axis=1)
            upper = t[np.arange(n), face]
            ok = lower <= upper
            t_in[k] = np.where(ok, lower, np.inf)
            t_out[k] = np.where(ok, upper, -np.inf)
            n_out[k] = A[face]
        reach = np.zeros(n)
        part = np.full(n, -1)
        for _ in range(K):  # grow the piece that holds t = 0 over overlapping intervals
            joins = (t_in <= reach[None, :] + bridge) & (t_out > reach[None, :])
            cand = np.where(joins, t_out, -np.inf)
            best = np.argmax(cand, axis=0)
            new = cand[best, np.arange(n)]
            grow = new > reach
            if not np.any(grow):
                break
            reach = np.where(grow, new, reach)
            part = np.where(grow, best, part)
        normal = np.where(part[:, None] >= 0, n_out[np.maximum(part, 0), np.arange(n)], 0.0)
        return reach, normal


def _grid_subsample(points: np.ndarray, cells: int) -> np.ndarray:
    """One point per occupied cell of a grid ``cells`` cells across the points' extent (the
    one farthest from the centre, so the hull shrinks least)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    size = max(float(np.max(hi - lo)) / cells, 1e-9)
    keys = np.floor((points - lo) / size).astype(np.int64)
    far = -np.linalg.norm(points - points.mean(axis=0), axis=1)
    order = np.lexsort((far, keys[:, 2], keys[:, 1], keys[:, 0]))
    k = keys[order]
    first = np.ones(len(k), dtype=bool)
    first[1:] = np.any(k[1:] != k[:-1], axis=1)
    return points[order[first]]


def _reindex(hull: ConvexHull) -> np.ndarray:
    lookup = np.full(len(hull.points), -1)
    lookup[hull.vertices] = np.arange(len(hull.vertices))
    return lookup[hull.simplices]


# --- antipodal pairs ------------------------------------------------------------------------

@dataclass(frozen=True)
class Pairs:
    """Antipodal contact pairs: p on the surface, q where the closing line p + t axis leaves
    the solid; ``axis`` from p to q (the inward normal at p); ``cos_q`` the cosine between
    the outward normal at q and the axis (1: exactly opposite normals)."""

    p: np.ndarray
    q: np.ndarray
    axis: np.ndarray
    width: np.ndarray
    cos_q: np.ndarray

    def __len__(self) -> int:
        return len(self.width)

    @property
    def centre(self) -> np.ndarray:
        return 0.5 * (self.p + self.q)

    def take(self, idx: Any) -> "Pairs":
        return Pairs(self.p[idx], self.q[idx], self.axis[idx], self.width[idx], self.cos_q[idx])


def antipodal_pairs(solid: Solid, points: np.ndarray, normals: np.ndarray, min_width: float,
                    max_width: float, cone_deg: float) -> Pairs:
    """Every surface point's closing line, cast inwards along its normal, kept when the
    width lies in [min_width, max_width] and the exit normal is within ``cone_deg`` of the
    line (the entry normal is on it by construction)."""
    axis = -normals / np.linalg.norm(normals, axis=1, keepdims=True)
    start = 1e-5
    t, n_exit = solid.exit_along(points + start * axis, axis)
    width = t + start
    cos_q = np.einsum("ij,ij->i", n_exit, axis)
    keep = (t > 0) & (width >= min_width) & (width <= max_width) & (cos_q >= np.cos(np.radians(cone_deg)))
    q = points + width[:, None] * axis
    return Pairs(points[keep], q[keep], axis[keep], width[keep], cos_q[keep])


def spread_pairs(pairs: Pairs, n: int, first: np.ndarray, min_shift: float,
                 min_turn_deg: float, quality: np.ndarray | None = None) -> Pairs:
    """At most ``n`` pairs, best first by ``quality`` (default ``cos_q``) among those whose
    centre is not within ``min_shift`` of a kept one with a closing axis within
    ``min_turn_deg`` (either sign); the pair whose centre is nearest ``first`` (the
    centroid) goes first, so the simplest grasp is always among them."""
    if len(pairs) == 0:
        return pairs
    c = pairs.centre
    order = np.argsort(-(pairs.cos_q if quality is None else quality), kind="stable")
    nearest = int(np.argmin(np.linalg.norm(c - first, axis=1)))
    order = np.concatenate([[nearest], order[order != nearest]])
    cos_min = np.cos(np.radians(min_turn_deg))
    kept: list[int] = []
    kc = np.zeros((0, 3))
    ka = np.zeros((0, 3))
    for i in order:
        if len(kept):
            close = (np.linalg.norm(kc - c[i], axis=1) < min_shift) & (np.abs(ka @ pairs.axis[i]) > cos_min)
            if np.any(close):
                continue
        kept.append(int(i))
        kc = np.vstack([kc, c[i]])
        ka = np.vstack([ka, pairs.axis[i]])
        if len(kept) == n:
            break
    return pairs.take(np.array(kept, dtype=int))


# --- hand frames ----------------------------------------------------------------------------

def frames_about(closing: np.ndarray, n_roll: int, max_up: float) -> tuple[np.ndarray, np.ndarray]:
    """Hand rotations (M, 3, 3) whose y is each closing axis and whose approach z turns
    about it in ``n_roll`` steps, starting from the most downward approach; those whose
    approach points up more than ``max_up`` (z component) are left out. Returns the
    rotations and, per rotation, the index of its closing axis."""
    y = closing / np.linalg.norm(closing, axis=1, keepdims=True)
    down = np.array([0.0, 0.0, -1.0])
    u = down[None, :] - y * (y @ down)[:, None]
    flat = np.linalg.norm(u, axis=1) < 1e-6  # a vertical closing axis: start horizontal
    u[flat] = np.cross(y[flat], [1.0, 0.0, 0.0])
    u[flat & (np.linalg.norm(u, axis=1) < 1e-6)] = [0.0, 1.0, 0.0]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(y, u)
    phi = 2.0 * np.pi * np.arange(n_roll) / n_roll
    z = np.cos(phi)[None, :, None] * u[:, None, :] + np.sin(phi)[None, :, None] * v[:, None, :]
    yy = np.broadcast_to(y[:, None, :], z.shape)
    x = np.cross(yy, z)
    R = np.stack([x, yy, z], axis=-1).reshape(-1, 3, 3)
    owner = np.repeat(np.arange(len(y)), n_roll)
    keep = R[:, 2, 2] <= max_up
    return R[keep], owner[keep]


def make_poses(R: np.ndarray, tcp: np.ndarray, tcp_offset: float) -> np.ndarray:
    """(M, 4, 4) flange poses whose grasp centre (``tcp_offset`` along z) is at ``tcp``."""
    T = np.zeros((len(R), 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = tcp - tcp_offset * R[:, :, 2]
    T[:, 3, 3] = 1.0
    return T


# --- the open hand --------------------------------------------------------------------------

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
        local = SIGNS[None, :, :] * self.halves[:, None, :]  # (B, 8, 3)
        return (np.einsum("bij,bkj->bki", self.rotations, local) + self.centers[:, None, :]).reshape(-1, 3)

    @property
    def reach_z(self) -> float:
        """How far the hand reaches along its approach (the farthest corner's z)."""
        return float(self.corners()[:, 2].max())


def swept_hits(points: np.ndarray, T: np.ndarray, boxes: HandBoxes, travel: float,
               chunk: int = 128) -> np.ndarray:
    """(M,) for each hand pose T (M, 4, 4): does an open-hand box meet a point anywhere on
    the straight approach from ``travel`` back along the hand's z to T? Relative to the
    hand, a point then runs from p + travel e_z down to p: a segment, slab-tested against
    each box."""
    M = len(T)
    out = np.zeros(M, dtype=bool)
    for s in range(0, M, chunk):
        Tc = T[s:s + chunk]
        R = Tc[:, :3, :3]
        ph = np.matmul(points[None, :, :], R) - np.matmul(Tc[:, None, :3, 3], R)
        hit = np.zeros(len(Tc), dtype=bool)
        for c, Rb, h in zip(boxes.centers, boxes.rotations, boxes.halves):
            reach = np.abs(Rb) @ h
            d = ph - c
            # a cheap footprint test first: the box's bounding extents across z
            near = (np.abs(d[..., 0]) <= reach[0]) & (np.abs(d[..., 1]) <= reach[1]) \
                & (d[..., 2] <= reach[2]) & (d[..., 2] >= -reach[2] - travel)
            if not np.any(near):
                continue
            if np.allclose(np.abs(Rb), np.eye(3), atol=1e-9):
                hit |= np.any(near, axis=1)
                continue
            k_idx, p_idx = np.nonzero(near)
            pb = d[k_idx, p_idx] @ Rb  # into the box frame
            v = Rb[2, :]  # e_z of {H} in the box frame
            with np.errstate(divide="ignore", invalid="ignore"):
                u1, u2 = (-h - pb) / v, (h - pb) / v
            lo, hi = np.minimum(u1, u2), np.maximum(u1, u2)
            flat = np.abs(v) < 1e-12
            inside = np.abs(pb) <= h
            lo = np.where(flat, np.where(inside, -np.inf, np.inf), lo)
            hi = np.where(flat, np.where(inside, np.inf, -np.inf), hi)
            u_in, u_out = lo.max(axis=1), hi.min(axis=1)
            meets = (u_in <= u_out) & (u_out >= 0.0) & (u_in <= travel)
            hit[np.unique(k_idx[meets])] = True
        out[s:s + chunk] = hit
    return out


def table_gap(T: np.ndarray, boxes: HandBoxes, travel: float) -> np.ndarray:
    """(M,) the lowest height any box corner reaches on the straight approach from
    ``travel`` back along z to T (the path is straight, so at one of its ends)."""
    corners = boxes.corners()
    z_grasp = np.einsum("kj,pj->kp", T[:, 2, :3], corners) + T[:, 2, 3][:, None]
    z_start = z_grasp - travel * T[:, 2, 2][:, None]
    return np.minimum(z_grasp.min(axis=1), z_start.min(axis=1))


def back_off_table(T: np.ndarray, boxes: HandBoxes, travel: float, clearance: float,
                   max_back: float) -> np.ndarray:
    """The hand poses T drawn back along their approach just enough that the lowest box
    corner clears the table by ``clearance``, by at most ``max_back`` (a low contact is then
    taken by the lower part of the pads, or the fingertips rest just over the table). Poses
    that clear it already, or approach upwards, are unchanged."""
    gap = table_gap(T, boxes, travel)
    down = -T[:, 2, 2]  # how much of a step back along -z lifts the hand
    with np.errstate(divide="ignore", invalid="ignore"):
        back = np.where((gap < clearance) & (down > 1e-6), (clearance - gap) / down, 0.0)
    back = np.where(back <= max_back, back, 0.0)  # too far: leave it, the filter rejects it
    out = T.copy()
    out[:, :3, 3] -= back[:, None] * T[:, :3, 2]
    return out


def at_table_height(T: np.ndarray, boxes: HandBoxes, height: float, reach: float) -> np.ndarray:
    """The downward-approaching hand poses of T moved along their approach until the lowest
    box corner at the grasp is ``height`` over the table; those that would move farther
    than ``reach`` are left out."""
    corners = boxes.corners()
    low = (np.einsum("kj,pj->kp", T[:, 2, :3], corners) + T[:, 2, 3][:, None]).min(axis=1)
    down = -T[:, 2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        move = (low - height) / down  # along +z (the approach)
    keep = (down > 0.5) & (np.abs(move) <= reach)
    out = T[keep].copy()
    out[:, :3, 3] += move[keep, None] * out[:, :3, 2]
    return out


def perturbed(T: np.ndarray, tcp_offset: float, offset: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """The hand poses T (M, 4, 4) moved by ``offset`` (hand axes, m) and turned by
    ``rotvec`` (hand axes, rad) about the grasp centre: how an estimate's error moves the
    planned hand (margins.estimate_for_hand_error builds the same motion as a pose error)."""
    from scipy.spatial.transform import Rotation

    D = np.eye(4)
    D[:3, :3] = Rotation.from_rotvec(np.asarray(rotvec, float)).as_matrix()
    tcp = np.array([0.0, 0.0, tcp_offset])
    D[:3, 3] = np.asarray(offset, float) + tcp - D[:3, :3] @ tcp
    return T @ D


# --- what the pads close on -----------------------------------------------------------------

def pad_contacts(points_h: np.ndarray, normals_h: np.ndarray, boxes: HandBoxes,
                 friction_cone_deg: float, band: float = 0.002) -> dict[str, float] | None:
    """The contact pair between a parallel gripper's pads, the hand at the grasp.

    Points in the pad slab (the pads' x and z extent, between the open pads): their
    extremes along the closing axis y are the two contacts. None when fewer than four
    points lie between the pads. Returns the width, the centre (y), the antipodal quality
    (the smaller, over the two sides, of the median cosine between the outward normals
    there and the closing axis), ``in_cone`` (both sides inside the friction cone) and the
    share of the pad height the object covers."""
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
    # median: a few corner normals do not decide
    q_hi, q_lo = float(np.median(n[hi, 1])), float(np.median(-n[lo, 1]))
    quality = min(q_hi, q_lo)
    coverage = float(np.ptp(p[:, 2]) / max(z_hi - z_lo, 1e-9))
    return {"width": y_max - y_min, "center_y": 0.5 * (y_min + y_max), "antipodal": quality,
            "in_cone": float(quality >= np.cos(np.radians(friction_cone_deg))),
            "coverage": min(1.0, coverage), "n": float(len(p))}


def enclosed(points_h: np.ndarray, boxes: HandBoxes, depth: float) -> tuple[int, float]:
    """What an open enveloping hand's fingers can wrap: how many points lie between them,
    at least ``depth`` short of the fingertips along z, and how far the fingertips reach
    beyond the object's widest section there (its points widest across the closing axis y:
    fingers that close below it cradle the object, above it they squeeze it out)."""
    corners = boxes.corners()
    k_palm = int(np.argmin(boxes.centers[:, 2]))
    palm_top = float(boxes.centers[k_palm, 2] + (np.abs(boxes.rotations[k_palm]) @ boxes.halves[k_palm])[2])
    fingers = [k for k in range(len(boxes.centers)) if k != k_palm]
    x_half = float(max(abs(boxes.centers[k, 0]) + (np.abs(boxes.rotations[k]) @ boxes.halves[k])[0]
                       for k in fingers))
    y_in = float(min(np.abs(boxes.centers[k, 1]) - (np.abs(boxes.rotations[k]) @ boxes.halves[k])[1]
                     for k in fingers))
    tips = float(corners[:, 2].max())
    sel = (np.abs(points_h[:, 0]) <= x_half) & (np.abs(points_h[:, 1]) <= max(y_in, 0.0) + 0.02) \
        & (points_h[:, 2] >= palm_top) & (points_h[:, 2] <= tips)
    p = points_h[sel]
    n = int(np.count_nonzero(p[:, 2] <= tips - depth))
    if n == 0:
        return 0, -np.inf
    half = np.abs(p[:, 1])
    widest = float(np.mean(p[half >= 0.9 * half.max(), 2]))
    return n, tips - widest
