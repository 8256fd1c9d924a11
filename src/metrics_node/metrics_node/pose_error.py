"""Pose-error metrics of the paper (Sec. IV-B): one short function per metric.

Conventions (BOP's, so numbers compare with published ones): a pose is ``(R, t)`` with
``x_cam = R x_model + t``; translations, model points and symmetry translations are in
**mm**; rotation errors are returned in degrees (the columns are named ``_deg``); MSPD is
in pixels. ``syms`` is a symmetry set ``(R_s (S,3,3), t_s (S,3) mm)`` from
:func:`metrics_node.symmetry.symmetry_transformations` (identity first).

MSSD and MSPD minimise over up to ``315 x (1 + K)`` symmetries of a mesh with tens of
thousands of vertices. Both are evaluated for a chunk of symmetries at a time with matrix
products whose output is one number per (vertex, symmetry), instead of materialising every
transformed vertex; the chunk size bounds memory (see ``_chunks``).
"""
from __future__ import annotations

from typing import Any, Iterator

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


def _max_sq_dist_per_symmetry(P: Array, x: Array, Rs: Array, ts: Array) -> Array:
    """``max_x |P_x - (R_s x + t_s)|^2`` for every symmetry s, shape (S,).

    Expands the square so one matrix product per chunk gives all (vertex, symmetry) pairs:
    |P - R_s x - t_s|^2 = |P|^2 + |x|^2 + |t_s|^2 + 2 x.(R_s^T t_s) - 2 vec(P x^T).vec(R_s) - 2 P.t_s
    Round-off of the expansion is ~1e-12 of the squared model size; mssd() re-measures the
    winning symmetry directly, so the reported value has no such error.
    """
    base = np.sum(P * P, axis=1) + np.sum(x * x, axis=1)  # (N,)
    F = np.concatenate([x, (P[:, :, None] * x[:, None, :]).reshape(-1, 9), P], axis=1)  # (N, 15)
    out = np.empty(len(Rs))
    for c in _chunks(len(Rs), len(x)):
        R, t = Rs[c], ts[c]
        W = np.concatenate([2.0 * np.einsum("sji,sj->si", R, t), -2.0 * R.reshape(-1, 9),
                            -2.0 * t], axis=1)  # (c, 15)
        d2 = F @ W.T
        d2 += base[:, None]
        d2 += np.sum(t * t, axis=1)[None, :]
        out[c] = d2.max(axis=0)
    return out


def mssd(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
         pts: ArrayLike, syms: Symmetries) -> float:
    """MSSD (mm), paper eq. 7: ``min_S max_x |T_est x - T_gt S x|``."""
    x, (Rs, ts) = _points(pts), _syms(syms)
    P = _model_frame_estimate(_rot(R_est, "R_est"), _vec(t_est, "t_est"),
                              _rot(R_gt, "R_gt"), _vec(t_gt, "t_gt"), x)
    best = int(np.argmin(_max_sq_dist_per_symmetry(P, x, Rs, ts)))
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


def _max_sq_proj_dist_per_symmetry(uv_est: Array, x: Array, M: Array) -> Array:
    """``max_x |uv_est_x - pi(M_s x)|^2`` for every 3x4 projection M_s = K [R_gt R_s | R_gt t_s + t_gt].

    With rows (a, b, c) of M_s and x~ = (x, 1): u_s - u_est = (a.x~ - u_est c.x~) / c.x~, so
    numerators and depths for a chunk of symmetries are three matrix products, no loop.
    """
    xh = np.concatenate([x, np.ones((len(x), 1))], axis=1)  # (N, 4)
    Au = np.concatenate([xh, -uv_est[:, :1] * xh], axis=1)  # (N, 8)
    Av = np.concatenate([xh, -uv_est[:, 1:] * xh], axis=1)
    out = np.empty(len(M))
    for c in _chunks(len(M), len(x)):
        m = M[c]
        num_u = Au @ np.concatenate([m[:, 0], m[:, 2]], axis=1).T  # (N, c)
        num_v = Av @ np.concatenate([m[:, 1], m[:, 2]], axis=1).T
        depth = xh @ m[:, 2].T
        num_u *= num_u
        num_v *= num_v
        num_u += num_v
        num_u /= depth * depth
        out[c] = num_u.max(axis=0)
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
    return float(np.sqrt(np.min(_max_sq_proj_dist_per_symmetry(uv_est, x, M))))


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
