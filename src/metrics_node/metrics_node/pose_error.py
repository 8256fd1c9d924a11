"""Pose-error metrics of the paper (Sec. IV-B): one short function per metric.

Conventions (BOP's, so numbers compare with published ones): a pose is ``(R, t)`` with
``x_cam = R x_model + t``; translations, model points and symmetry translations are in
**mm**; rotation errors are returned in degrees (the columns are named ``_deg``); MSPD is
in pixels. ``syms`` is a symmetry set ``(R_s (S,3,3), t_s (S,3) mm)`` from
:func:`metrics_node.symmetry.symmetry_transformations` (identity first).

MSSD and MSPD minimise over up to ``315 x (1 + K)`` symmetries of a mesh with tens of
thousands of vertices. A chunk of symmetries is evaluated at a time with matrix products
whose output is one number per (vertex, symmetry), instead of materialising every
transformed vertex; the chunk size bounds memory (see ``_chunks``). An exact branch and
bound (``_min_over_symmetries``) bounds every symmetry from a few hundred extreme vertices
and evaluates only the few that can still win on all vertices: the same values, bit for
bit, as evaluating every pair, ~10x faster than that (and >100x than one symmetry at a time)
on the benchmark's 20 000 vertices x 630 symmetries (``python -m metrics_node.bench``).
"""
from __future__ import annotations

from typing import Any, Callable, Iterator

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from metrics_node.symmetry import discrete_symmetries, symmetry_transformations
from pose_estimate_bridge.errors import InputError

Array = NDArray[np.float64]
Symmetries = tuple[Array, Array]

# Elements of one (vertex x symmetry) work array: 2**20 doubles = 8 MiB; a handful live at once.
_CHUNK_ELEMENTS = 1 << 20


# --------------------------------------------------------------------------- input checks

def _finite(a: ArrayLike, shape: tuple[int | None, ...], name: str) -> Array:
    """``a`` as a float array of the given shape (None = any length), finite, else InputError."""
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} is not numeric ({exc})") from None
    if arr.ndim == 1 and len(shape) == 2 and shape[0] == 3 and shape[1] == 3 and arr.size == 9:
        arr = arr.reshape(3, 3)  # BOP files store R as 9 row-major values
    if arr.ndim != len(shape) or any(w is not None and s != w for s, w in zip(arr.shape, shape)):
        want = "x".join("N" if w is None else str(w) for w in shape)
        raise InputError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinite values")
    return arr


def _rot(R: ArrayLike, name: str) -> Array:
    return _finite(R, (3, 3), name)


def _vec(t: ArrayLike, name: str) -> Array:
    if np.ndim(t) == 2 and np.size(t) == 3:  # accept BOP's 3x1 column vectors too
        t = np.ravel(t)
    return _finite(t, (3,), name)


def _points(pts: ArrayLike) -> Array:
    p = _finite(pts, (None, 3), "model points")
    if len(p) == 0:
        raise InputError("model points are empty")
    return p


def _syms(syms: Symmetries) -> Symmetries:
    try:
        Rs, ts = syms
    except (TypeError, ValueError):
        raise InputError("symmetries must be a pair (R_s (S,3,3), t_s (S,3))") from None
    Rs, ts = _finite(Rs, (None, 3, 3), "symmetry rotations"), _finite(ts, (None, 3), "symmetry translations")
    if len(Rs) == 0 or len(Rs) != len(ts):
        raise InputError(f"symmetry set needs S >= 1 matching rotations and translations, "
                         f"got {len(Rs)} and {len(ts)}")
    return Rs, ts


def _chunks(n_sym: int, n_pts: int) -> Iterator[slice]:
    step = max(1, _CHUNK_ELEMENTS // n_pts)
    for start in range(0, n_sym, step):
        yield slice(start, min(start + step, n_sym))


# --------------------------------------------------------------------------- rotations

def _angle_of_rotations(M: Array) -> Array:
    """Angles (rad) of a stack of rotations (..., 3, 3): ``arccos((tr M - 1) / 2)``, clipped.

    The trace form of paper eq. 5 and the BOP toolkit, on purpose: real GT rotations are
    orthonormal only to ~1e-3 (YCB-V), and on such matrices other formulas (e.g. from the
    skew part) give different numbers. The price: round-off in the trace limits its
    resolution near zero to ~3e-8 rad (2e-6 deg), so a perfect estimate reads ~1e-6 deg.
    """
    cos = (np.trace(M, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def _angle_between(u: Array, v: Array) -> Array:
    """Angles (rad) between vectors (..., 3), robust near 0 and pi."""
    return np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.sum(u * v, axis=-1))


def _continuous_axes(info: Any) -> list[Array]:
    axes = []
    for k, (axis, _) in enumerate(getattr(info, "symmetries_continuous", ()) or ()):
        a = _finite(np.ravel(axis), (3,), f"object {info.obj_id}: continuous symmetry {k} axis")
        if not np.linalg.norm(a) > 0:
            raise InputError(f"object {info.obj_id}: continuous symmetry {k} has a zero axis")
        axes.append(a / np.linalg.norm(a))
    return axes


def rotation_error_deg(R_est: ArrayLike, R_gt: ArrayLike, info: Any = None) -> float:
    """Symmetry-aware rotation error (deg), paper eq. 5-6.

    - no symmetry: the angle of ``R_est R_gt^T``;
    - discrete symmetries S (identity included), eq. 5 as written:
      ``min_S arccos((tr(R_est S R_gt^T) - 1) / 2)``, i.e. the symmetry applied to the
      estimate. For a set closed under inversion this equals comparing R_est with R_gt S;
      real models_info flips are not exact involutions (LM-O egg box 179.81 deg, glue
      178.47 deg), and this form is the one that reproduces the authors' published errors;
    - a continuous symmetry axis ``a``: the angle between the axis as placed by the
      estimate and by the GT, ``arccos(a^T R_est^T R_gt a)``; with discrete symmetries as
      well (e.g. a cylinder's end-for-end flip) the estimate's axis is ``R_est S a``,
      minimised over S; with several continuous axes, the smallest such angle.
    """
    R_e, R_g = _rot(R_est, "R_est"), _rot(R_gt, "R_gt")
    disc = np.eye(3)[None] if info is None else discrete_symmetries(info)[0]
    axes = [] if info is None else _continuous_axes(info)
    R_e_sym = R_e @ disc  # (S, 3, 3): the estimate under every discrete symmetry
    if axes:
        angles = [_angle_between(R_e_sym @ a, R_g @ a) for a in axes]
        return float(np.degrees(np.min(angles)))
    return float(np.degrees(np.min(_angle_of_rotations(R_e_sym @ R_g.T))))


# --------------------------------------------------------------------------- translations

def translation_error_mm(t_est: ArrayLike, t_gt: ArrayLike) -> float:
    """Euclidean distance between the two translations (mm)."""
    return float(np.linalg.norm(_vec(t_est, "t_est") - _vec(t_gt, "t_gt")))


def translation_error_view_mm(t_est: ArrayLike, t_gt: ArrayLike) -> float:
    """|component of (t_est - t_gt) along the camera ray through t_gt| (mm), i.e. the depth error."""
    t_e, t_g = _vec(t_est, "t_est"), _vec(t_gt, "t_gt")
    dist = np.linalg.norm(t_g)
    if dist == 0.0:
        raise InputError("t_gt is at the camera centre: the viewing ray is undefined")
    return float(abs(np.dot(t_e - t_g, t_g / dist)))


# --------------------------------------------------------------------------- surface distances

def _transform(R: Array, t: Array, pts: Array) -> Array:
    return pts @ R.T + t


def add(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
        pts: ArrayLike) -> float:
    """ADD (mm): mean distance between corresponding model points in the two poses."""
    p = _points(pts)
    d = _transform(_rot(R_est, "R_est"), _vec(t_est, "t_est"), p) \
        - _transform(_rot(R_gt, "R_gt"), _vec(t_gt, "t_gt"), p)
    return float(np.mean(np.linalg.norm(d, axis=1)))


def adi(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
        pts: ArrayLike) -> float:
    """ADI (mm): mean distance from each GT-posed point to the nearest estimate-posed point."""
    p = _points(pts)
    est = _transform(_rot(R_est, "R_est"), _vec(t_est, "t_est"), p)
    gt = _transform(_rot(R_gt, "R_gt"), _vec(t_gt, "t_gt"), p)
    nearest, _ = cKDTree(est).query(gt, k=1)
    return float(np.mean(nearest))


def is_symmetric(info: Any) -> bool:
    """True when models_info lists any discrete or continuous symmetry for the object."""
    flag = getattr(info, "is_symmetric", None)
    if flag is not None:
        return bool(flag() if callable(flag) else flag)
    disc = getattr(info, "symmetries_discrete", None)
    return bool((disc is not None and len(disc) > 0) or getattr(info, "symmetries_continuous", ()))


def add_s(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
          pts: ArrayLike, info: Any) -> float:
    """ADD(-S) (mm): ADI for an object with any symmetry, ADD otherwise."""
    metric = adi if is_symmetric(info) else add
    return metric(R_est, t_est, R_gt, t_gt, pts)


def _model_frame_estimate(R_e: Array, t_e: Array, R_g: Array, t_g: Array, p: Array) -> Array:
    """The estimate-posed points expressed in the GT model frame: ``R_g^T (R_e x + t_e - t_g)``.

    Distances are invariant under the rigid map, and the GT side then becomes just the
    symmetry applied to the model, ``R_s x + t_s``.
    """
    return p @ (R_g.T @ R_e).T + R_g.T @ (t_e - t_g)


# ----------------------------------------------- min over symmetries of a max over vertices
#
# MSSD and MSPD are ``min_s max_x e_s(x)``. Evaluating every (vertex, symmetry) pair costs
# N x S (20 000 x 630 in the benchmark); branch and bound gets the same minimum from a few
# hundred probe vertices for every symmetry plus all vertices for a handful of symmetries.

_PROBE_DIRECTIONS = 256
_PROBE_CACHE: dict[tuple, NDArray[np.intp]] = {}
_PROBE_CACHE_SIZE = 64


def _sphere_directions(n: int) -> Array:
    """n unit vectors spread evenly over the sphere (Fibonacci lattice), deterministic."""
    z = 1.0 - (2.0 * np.arange(n) + 1.0) / n
    a = np.pi * (3.0 - np.sqrt(5.0)) * np.arange(n)
    r = np.sqrt(1.0 - z * z)
    return np.c_[r * np.cos(a), r * np.sin(a), z]


def _probe_vertices(x: Array) -> NDArray[np.intp]:
    """Indices of the model's extreme vertices along 256 directions (cached by content).

    Each is a vertex of the convex hull, and together they sample the hull evenly by facet
    orientation. The max of a convex per-vertex error (MSSD's) lies on a hull vertex, so the
    max over these is close to the full max (exactness needs only that they are a subset).
    Unlike a qhull hull this needs no fallback for flat or degenerate models and stays small
    for models whose hull holds most vertices (a finely sampled cylinder).
    """
    # Python's bytes hash is the fastest content key here (0.1 ms for 20 000 vertices). A
    # collision would only hand over another model's probe indices, which (shape-checked)
    # still give a valid bound: values stay exact, only the pruning could weaken.
    key = (x.shape, hash(x.tobytes()))
    hit = _PROBE_CACHE.get(key)
    if hit is None:
        if len(_PROBE_CACHE) >= _PROBE_CACHE_SIZE:
            _PROBE_CACHE.clear()
        hit = np.unique(np.argmax(_sphere_directions(_PROBE_DIRECTIONS) @ x.T, axis=1))
        _PROBE_CACHE[key] = hit
    return hit


# max_sq(rows, s[, only]): per symmetry in s the max over the rows of its squared error.
MaxSq = Callable[..., Array]


# OpenBLAS runs a product of fewer multiply-adds than this on one thread; the search keeps
# its products below it, since a threaded product stalls while the other core is busy.
_ONE_THREAD_PRODUCT = 1 << 18


def _max_in_row_blocks(max_sq: MaxSq, rows: tuple[Array, ...], s: NDArray[np.intp]) -> Array:
    """``max_sq(rows, s)`` as the max over blocks of rows, each a small (one-thread) product."""
    block = max(2, _ONE_THREAD_PRODUCT // (16 * len(s)))  # 16 >= columns of the row terms
    return np.max([max_sq(tuple(r[i:i + block] for r in rows), s)
                   for i in range(0, len(rows[0]), block)], axis=0)


def _min_over_symmetries(max_sq: MaxSq, rows: tuple[Array, ...], n_sym: int,
                         probe: NDArray[np.intp], scale: float,
                         need_value: bool) -> tuple[float, int]:
    """``(min_s M_s, first argmin)`` with ``M_s = max_sq(rows, [s])``: the max over all vertices.

    ``rows`` are per-vertex arrays; ``max_sq(rows, s)`` gives the max over those rows for each
    symmetry in s. Exact branch and bound: the max over the probe vertices L_s <= M_s, so a
    symmetry with L_s > best (the smallest M found so far) cannot be the minimum and is never
    evaluated on all vertices. Symmetries are tried in increasing L_s, the best first, so
    usually one or two are. The margin ``1e-9 (best + scale)`` covers round-off between
    products of other shapes (~1e-14 of the squared operand size ``scale``). The candidates
    within the margin of the best (usually one) are finally recomputed as in the all-pairs
    evaluation (``max_sq(rows, all, only)``), so value (if ``need_value``) and index are
    those of it, bit for bit.
    """
    n_pts = len(rows[0])
    small = n_sym < 4 or 4 * len(probe) >= n_pts  # too small to gain anything
    lower = None if small else _max_in_row_blocks(max_sq, tuple(r[probe] for r in rows),
                                                  np.arange(n_sym))
    if lower is None or np.isnan(lower).any():  # NaN (0/0 at depth 0) has no order: all pairs
        values = max_sq(rows, np.arange(n_sym))
        best_s = int(np.argmin(values))
        return float(values[best_s]), best_s
    order = np.argsort(lower, kind="stable")
    max_batch = max(2, _CHUNK_ELEMENTS // n_pts)  # bounds memory like _chunks
    best, done, tried, size = np.inf, 0, [], 1
    while done < n_sym and lower[order[done]] <= best + 1e-9 * (best + scale):
        batch = order[done:done + size]
        batch = batch[lower[batch] <= best + 1e-9 * (best + scale)]
        values = _max_in_row_blocks(max_sq, rows, batch)
        tried += zip(values.tolist(), batch.tolist())
        best = min(best, float(values.min()))
        done, size = done + size, min(2 * size, max_batch)
    ties = [s for v, s in tried if v <= best + 1e-9 * (best + scale)]
    if not need_value and len(ties) == 1:
        return best, ties[0]
    # BLAS rounds a column differently with its place in the product (tail blocks use other
    # kernels), so the candidates are recomputed within the chunks of the all-pairs pass.
    only = np.zeros(n_sym, dtype=bool)
    only[ties] = True
    values = max_sq(rows, np.arange(n_sym), only)
    best_s = int(np.argmin(values))
    return float(values[best_s]), best_s


# --------------------------------------------------------------------------- MSSD, MSPD

def _sq_dist_rows(P: Array, x: Array) -> tuple[Array, Array]:
    """Per-vertex terms of ``_max_sq_dist``: F (N, 15) and |P|^2 + |x|^2 (N,)."""
    F = np.empty((len(x), 15))
    F[:, :3], F[:, 12:] = x, P
    np.einsum("ni,nj->nij", P, x, out=F[:, 3:12].reshape(-1, 3, 3))  # P x^T, into a view of F
    return F, np.sum(P * P, axis=1) + np.sum(x * x, axis=1)


def _max_sq_dist(F: Array, base: Array, Rs: Array, ts: Array,
                 only: NDArray[np.bool_] | None = None) -> Array:
    """``max_x |P_x - (R_s x + t_s)|^2`` per symmetry s (S,); with ``only``, those (inf else).

    Expands the square so one matrix product per chunk gives all (vertex, symmetry) pairs:
    |P - R_s x - t_s|^2 = |P|^2 + |x|^2 + |t_s|^2 + 2 x.(R_s^T t_s) - 2 vec(P x^T).vec(R_s) - 2 P.t_s
    Round-off of the expansion is ~1e-12 of the squared model size; mssd() re-measures the
    winning symmetry directly, so the reported value has no such error. With ``only`` the
    products still span whole chunks, so the kept columns round exactly as without it.
    """
    out = np.full(len(Rs), np.inf)
    for c in _chunks(len(Rs), len(F)):
        want = slice(None) if only is None else np.flatnonzero(only[c])
        if only is not None and len(want) == 0:
            continue
        R, t = Rs[c], ts[c]
        W = np.concatenate([2.0 * np.einsum("sji,sj->si", R, t), -2.0 * R.reshape(-1, 9),
                            -2.0 * t], axis=1)  # (c, 15)
        d2 = (F @ W.T)[:, want]
        d2 += base[:, None]
        d2 += np.sum(t * t, axis=1)[None, want]
        out[c][want] = d2.max(axis=0)
    return out


def mssd(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
         pts: ArrayLike, syms: Symmetries) -> float:
    """MSSD (mm), paper eq. 7: ``min_S max_x |T_est x - T_gt S x|``."""
    x, (Rs, ts) = _points(pts), _syms(syms)
    P = _model_frame_estimate(_rot(R_est, "R_est"), _vec(t_est, "t_est"),
                              _rot(R_gt, "R_gt"), _vec(t_gt, "t_gt"), x)
    scale = (np.abs(P).max() + np.abs(x).max() + np.abs(ts).max()) ** 2
    def max_sq(rows: tuple[Array, ...], s: NDArray[np.intp], only: Any = None) -> Array:
        return _max_sq_dist(*rows, Rs[s], ts[s], only)
    _, best = _min_over_symmetries(max_sq, _sq_dist_rows(P, x), len(Rs), _probe_vertices(x),
                                   scale, need_value=False)
    return float(np.max(np.linalg.norm(P - _transform(Rs[best], ts[best], x), axis=1)))


def _camera(K: ArrayLike) -> Array:
    K = _finite(K, (3, 3), "camera matrix K")
    if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0.0, 0.0, 1.0]):
        raise InputError(f"camera matrix K must have positive focal lengths and last row "
                         f"0 0 1, got {K.tolist()}")
    return K


def _project(K: Array, pts_cam: Array) -> Array:
    h = pts_cam @ K.T
    return h[:, :2] / h[:, 2:3]


def _proj_rows(uv_est: Array, x: Array) -> tuple[Array, Array, Array]:
    """Per-vertex terms of ``_max_sq_proj_dist``: x~ = (x, 1), (x~, -u_est x~), (x~, -v_est x~)."""
    xh = np.concatenate([x, np.ones((len(x), 1))], axis=1)  # (N, 4)
    return (xh, np.concatenate([xh, -uv_est[:, :1] * xh], axis=1),
            np.concatenate([xh, -uv_est[:, 1:] * xh], axis=1))


def _max_sq_proj_dist(xh: Array, Au: Array, Av: Array, M: Array,
                      only: NDArray[np.bool_] | None = None) -> Array:
    """``max_x |uv_est_x - pi(M_s x)|^2`` for every 3x4 projection M_s = K [R_gt R_s | R_gt t_s + t_gt].

    With rows (a, b, c) of M_s and x~ = (x, 1): u_s - u_est = (a.x~ - u_est c.x~) / c.x~, so
    numerators and depths for a chunk of symmetries are three matrix products, no loop.
    ``only``: as in ``_max_sq_dist``.
    """
    out = np.full(len(M), np.inf)
    for c in _chunks(len(M), len(xh)):
        want = slice(None) if only is None else np.flatnonzero(only[c])
        if only is not None and len(want) == 0:
            continue
        m = M[c]
        num_u = (Au @ np.concatenate([m[:, 0], m[:, 2]], axis=1).T)[:, want]  # (N, c)
        num_v = (Av @ np.concatenate([m[:, 1], m[:, 2]], axis=1).T)[:, want]
        depth = (xh @ m[:, 2].T)[:, want]
        num_u *= num_u
        num_v *= num_v
        num_u += num_v
        num_u /= depth * depth
        out[c][want] = num_u.max(axis=0)
    return out


def mspd(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
         pts: ArrayLike, syms: Symmetries, K: ArrayLike) -> float:
    """MSPD (px), paper eq. 8: ``min_S max_x |pi(T_est x) - pi(T_gt S x)|`` with intrinsics K."""
    x, (Rs, ts), K = _points(pts), _syms(syms), _camera(K)
    R_e, t_e = _rot(R_est, "R_est"), _vec(t_est, "t_est")
    R_g, t_g = _rot(R_gt, "R_gt"), _vec(t_gt, "t_gt")
    uv_est = _project(K, _transform(R_e, t_e, x))
    # Per symmetry the GT-side projection matrix K [R_g R_s | R_g t_s + t_g], (S, 3, 4).
    M = K @ np.concatenate([R_g @ Rs, (ts @ R_g.T + t_g)[:, :, None]], axis=2)
    def max_sq(rows: tuple[Array, ...], s: NDArray[np.intp], only: Any = None) -> Array:
        return _max_sq_proj_dist(*rows, M[s], only)
    best, _ = _min_over_symmetries(max_sq, _proj_rows(uv_est, x), len(M), _probe_vertices(x),
                                   float(np.abs(uv_est).max()) ** 2, need_value=True)
    return float(np.sqrt(best))


# --------------------------------------------------------------------------- all at once

METRIC_KEYS = ("re_deg", "te_mm", "te_view_mm", "add_s_mm", "mssd_mm", "mspd_px")


def pose_errors(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
                info: Any, pts: ArrayLike, K: ArrayLike,
                syms: Symmetries | None = None) -> dict[str, float]:
    """Every metric of one estimate against its GT instance, keyed as in the trials table."""
    if syms is None:
        syms = symmetry_transformations(info)
    return {
        "re_deg": rotation_error_deg(R_est, R_gt, info),
        "te_mm": translation_error_mm(t_est, t_gt),
        "te_view_mm": translation_error_view_mm(t_est, t_gt),
        "add_s_mm": add_s(R_est, t_est, R_gt, t_gt, pts, info),
        "mssd_mm": mssd(R_est, t_est, R_gt, t_gt, pts, syms),
        "mspd_px": mspd(R_est, t_est, R_gt, t_gt, pts, syms, K),
    }
