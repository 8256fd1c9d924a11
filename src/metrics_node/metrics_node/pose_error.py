"""Pose-error metrics of the paper (Sec. IV-B): one short function per metric.

Conventions (BOP's, so numbers compare with published ones): a pose is ``(R, t)`` with
``x_cam = R x_model + t``; translations, model points and symmetry translations are in
**mm**; rotation errors are returned in degrees (the columns are named ``_deg``); MSPD is
in pixels. ``syms`` is a symmetry set ``(R_s (S,3,3), t_s (S,3) mm)`` from
:func:`metrics_node.symmetry.symmetry_transformations` (identity first).

Every surface distance is the BOP toolkit's definition on the poses **as given**: both
posed point sets in the camera frame, ``R x + t`` with R exactly as read. Real GT rotations
are not exactly orthonormal (LM-O: max |R R^T - I| 9.6e-3, det up to 1.014), so nothing here
inverts a GT rotation by transposing it or moves the GT side into a model frame; the one
inverse taken (ADI, the estimate's) is a true matrix inverse, and what the metric measures
is always re-measured in the camera frame. :mod:`metrics_node.reference` holds the plain
loops of the same definitions that the tests and ``bench metrics`` compare against (1e-9).

Speed: a model is prepared once (:class:`ModelPoints`: points checked, per-model indexes
built lazily), then per pose
- ADD is one compiled pass over the vertices (:mod:`metrics_node.kernels`);
- ADI finds each GT-posed vertex's nearest estimate-posed vertex by walking a Delaunay graph
  of the model built once per model (exact, see ``kernels.adi_sum``), not by building a
  KD-tree per pose;
- MSSD and MSPD are ``min_s max_x e_s(x)`` over up to ``315 x (1 + K)`` symmetries. MSSD's
  per-vertex error is convex, so only the hull's vertices count. Up to 16 symmetries each is
  one compiled pass (MSPD's stops once a vertex shows that the symmetry cannot be the
  minimum, and measures only the blocks of vertices whose bounding box can hold the worst
  one, see ``kernels.worst_projected``); beyond, an exact branch and bound bounds every symmetry from a few
  hundred extreme vertices, evaluates the few that can still win on all vertices with
  matrix products (one number per (vertex, symmetry) pair, a chunk of symmetries at a time),
  and re-measures those candidates directly.
One pose of ADD, or of MSSD and MSPD with up to 16 symmetries, is one compiled call that
forms the GT side per symmetry and checks the poses (and K) itself, taking float64 arrays
of any layout as they are: about a microsecond of Python and dispatch per call, which
otherwise dominated a small model's metrics.
:func:`surface_errors` does ADD(-S), MSSD and MSPD for many poses of one object in one call
each, which is how ``metrics`` evaluates a submission.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from typing import Any, Callable, Iterator

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from metrics_node import kernels
from metrics_node.symmetry import discrete_symmetries, symmetry_transformations
from grasp_eval_core.errors import InputError

Array = NDArray[np.float64]
Symmetries = tuple[Array, Array]

# Elements of one (vertex x symmetry) work array: 2**20 doubles = 8 MiB; a handful live at once.
_CHUNK_ELEMENTS = 1 << 20


# --------------------------------------------------------------------------- input checks

def _finite(a: ArrayLike, shape: tuple[int | None, ...], name: str) -> Array:
    """``a`` as a float array of the given shape (None = any length), finite, else InputError."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == len(shape) \
            and (a.shape == shape or all(w is None or s == w for s, w in zip(a.shape, shape))) \
            and (a.size == 0 or math.isfinite(a.sum())):
        return a  # the common case, in a few microseconds (every pose of every metric)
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


# Checked read-only symmetry sets by identity (as symmetry_transformations returns them, cached
# per model), so a set is checked once, not once per pose; an entry holds its arrays.
_CHECKED_SYMS: OrderedDict[tuple[int, int], tuple[np.ndarray, np.ndarray, Symmetries]] = OrderedDict()


def _syms(syms: Symmetries) -> Symmetries:
    """``syms`` checked, as contiguous float arrays (cached for read-only arrays)."""
    try:
        Rs, ts = syms
    except (TypeError, ValueError):
        raise InputError("symmetries must be a pair (R_s (S,3,3), t_s (S,3))") from None
    # The common case first: a set seen before, found by identity, still read-only.
    hit = _CHECKED_SYMS.get((id(Rs), id(ts)))
    if hit is not None and hit[0] is Rs and hit[1] is ts \
            and not (Rs.flags.writeable or ts.flags.writeable):
        return hit[2]
    frozen = all(isinstance(a, np.ndarray) and not a.flags.writeable for a in (Rs, ts))
    checked = (np.ascontiguousarray(_finite(Rs, (None, 3, 3), "symmetry rotations")),
               np.ascontiguousarray(_finite(ts, (None, 3), "symmetry translations")))
    if len(checked[0]) == 0 or len(checked[0]) != len(checked[1]):
        raise InputError(f"symmetry set needs S >= 1 matching rotations and translations, "
                         f"got {len(checked[0])} and {len(checked[1])}")
    if frozen:
        _CHECKED_SYMS[(id(Rs), id(ts))] = (Rs, ts, checked)
        if len(_CHECKED_SYMS) > _PREPARED_SIZE:
            _CHECKED_SYMS.popitem(last=False)
    return checked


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


# --------------------------------------------------------------------------- prepared models

class ModelPoints:
    """A model's vertices (N, 3) in mm, checked once, with what the metrics build per model.

    Pass one to the metric functions instead of a raw array to skip the per-call check; a
    read-only array (as :meth:`BopDataset.model_points` returns) is prepared once and then
    found again by identity. The nearest-vertex index for ADI is built on first use.
    """

    def __init__(self, pts: ArrayLike) -> None:
        x = np.ascontiguousarray(_finite(pts, (None, 3), "model points"))
        if len(x) == 0:
            raise InputError("model points are empty")
        x.setflags(write=False)
        self.x: Array = x
        self.xT: Array = np.ascontiguousarray(x.T)  # (3, N): contiguous rows for the kernels
        self.extent = float(np.abs(x).max())
        self._probe: NDArray[np.intp] | None = None
        self._sites: _NearestSites | None = None
        self._hull: ModelPoints | None = None
        self._projection: ProjectionBlocks | None = None

    def __len__(self) -> int:
        return len(self.x)

    @property
    def probe(self) -> NDArray[np.intp]:
        if self._probe is None:
            self._probe = _probe_vertices(self.x)
        return self._probe

    @property
    def hull(self) -> "ModelPoints":
        """The model's convex-hull vertices (all vertices when qhull finds no 3-D hull).

        MSSD's per-vertex error ``|D x + d|`` is convex in x, so its max over the model is
        attained on a hull vertex: MSSD needs only these, exactly.
        """
        if self._hull is None:
            from scipy.spatial import ConvexHull, QhullError
            try:
                keep = np.sort(ConvexHull(self.x).vertices)
            except (QhullError, ValueError):
                keep = np.arange(len(self.x))
            self._hull = self if len(keep) == len(self.x) else ModelPoints(self.x[keep])
        return self._hull

    @property
    def projection(self) -> "ProjectionBlocks":
        """The vertices as MSPD's kernel reads them (see :class:`ProjectionBlocks`)."""
        if self._projection is None:
            self._projection = ProjectionBlocks(self.x, self.probe, self.extent)
        return self._projection

    @property
    def sites(self) -> "_NearestSites":
        if self._sites is None:
            self._sites = _NearestSites(self.x)
        return self._sites


# Prepared read-only arrays by identity, most recent last; an entry holds its array, so an
# id is not reused while it is here. A dataset has a few dozen models at most.
_PREPARED: OrderedDict[int, tuple[np.ndarray, ModelPoints]] = OrderedDict()
_PREPARED_SIZE = 64


def model_points(pts: ArrayLike | ModelPoints) -> ModelPoints:
    """``pts`` prepared for the metrics (checked; cached for read-only arrays)."""
    if isinstance(pts, ModelPoints):
        return pts
    hit = _PREPARED.get(id(pts))  # the common case first: an array seen before, still read-only
    if hit is not None and hit[0] is pts and not pts.flags.writeable:
        _PREPARED.move_to_end(id(pts))
        return hit[1]
    if not (isinstance(pts, np.ndarray) and not pts.flags.writeable):
        return ModelPoints(pts)
    prepared = ModelPoints(pts)
    _PREPARED[id(pts)] = (pts, prepared)
    if len(_PREPARED) > _PREPARED_SIZE:
        _PREPARED.popitem(last=False)
    return prepared


# --------------------------------------------------------------------------- ADD, ADI

def add(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
        pts: ArrayLike | ModelPoints) -> float:
    """ADD (mm): mean distance between corresponding model points in the two poses."""
    return _one_pose(kernels.add_one, model_points(pts).xT, (R_est, t_est, R_gt, t_gt), ())


_F64 = np.dtype(np.float64)


def _float_arrays(R_e: Any, t_e: Any, R_g: Any, t_g: Any) -> bool:
    """Whether a pose pair goes to a one-pose kernel as it is (the common case, a few
    microseconds a call): float64 arrays, the rotations 2-D and the translations 1-D.

    The kernels are compiled for float64 arrays of any layout alone (their dispatch refuses
    anything else with TypeError, after ~80 us), and check shapes and values themselves: a
    negative result means refused, and the caller's checks then name the bad input.
    """
    return (type(R_e) is type(t_e) is type(R_g) is type(t_g) is np.ndarray
            and R_e.dtype is t_e.dtype is R_g.dtype is t_g.dtype is _F64
            and R_e.ndim == R_g.ndim == 2 and t_e.ndim == t_g.ndim == 1)


def _one_pose(kernel: Callable[..., float], xT: Array, pose: tuple[ArrayLike, ...],
              extra: tuple, K: ArrayLike | None = None) -> float:
    """``kernel(xT, R_est, t_est, R_gt, t_gt, *extra[, K])``: a one-pose kernel, given the
    arrays as they are when they are float arrays, else (or when the kernel refuses them)
    after the checks that name the bad input; K, if given, is checked before the poses."""
    if _float_arrays(*pose):
        if K is not None and not (type(K) is np.ndarray and K.dtype is _F64 and K.ndim == 2):
            K = _camera(K)  # a list, integers, 9 values: checked here, a float array after
        value = kernel(xT, *pose, *extra, *(() if K is None else (K,)))
        if value >= 0.0:
            return value
    R_e, t_e, R_g, t_g = pose
    camera = () if K is None else (_camera(K),)
    return kernel(xT, _rot(R_e, "R_est"), _vec(t_e, "t_est"), _rot(R_g, "R_gt"),
                  _vec(t_g, "t_gt"), *extra, *camera)


def _morton_order(p: Array, bits: int = 10) -> NDArray[np.intp]:
    """Indices that sort points along a Z-order curve over their bounding box."""
    q = ((p - p.min(0)) / (float(np.ptp(p, axis=0).max()) or 1.0) * (2 ** bits - 1)).astype(np.uint64)
    code = np.zeros(len(p), np.uint64)
    for bit in range(bits):
        for k in range(3):
            code |= ((q[:, k] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + k)
    return np.argsort(code, kind="stable")


class ProjectionBlocks:
    """A model's vertices for ``kernels.worst_projected``, built once per model: in Morton
    (Z-curve) order as ``xT`` (3, N), so that each run of PROJECTED_BLOCK of them is compact,
    with each block's box ``centre`` +- ``half`` (3, B), and the probe vertices' positions in
    that order. MSPD's worst vertex is searched only in the blocks whose box can hold it."""

    def __init__(self, x: Array, probe: NDArray[np.intp], extent: float) -> None:
        order = _morton_order(x)
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        xm = x[order]
        self.xT: Array = np.ascontiguousarray(xm.T)
        starts = np.arange(0, len(xm), kernels.PROJECTED_BLOCK)
        lo, hi = np.minimum.reduceat(xm, starts, axis=0), np.maximum.reduceat(xm, starts, axis=0)
        centre = 0.5 * (lo + hi)
        # Wide enough that every vertex is inside whatever the rounding of the centre.
        reach = np.maximum(hi - centre, centre - lo) * (1.0 + 1e-9) + 1e-12 * (extent + 1.0)
        self.centre: Array = np.ascontiguousarray(centre.T)  # (3, B): the bounds vectorise
        self.half: Array = np.ascontiguousarray(reach.T)
        self.probe: NDArray[np.int64] = np.ascontiguousarray(rank[probe], dtype=np.int64)
        for a in (self.xT, self.centre, self.half, self.probe):
            a.setflags(write=False)

    @property
    def arrays(self) -> tuple[Array, Array, NDArray[np.int64]]:
        """``(centre, half, probe)``, the kernels' arguments after the projections."""
        return self.centre, self.half, self.probe


class _NearestSites:
    """Per model: its distinct vertices ("sites") and what finds the nearest one to a point.

    The Delaunay graph of the sites (qhull) with each site's neighbours sorted by distance,
    and a coarse grid of the nearest site to each cell centre (the walk's start), all built
    once per model (~0.1-2 s for 10-20 k vertices).
    A model whose sites have no 3-D Delaunay triangulation (flat, collinear, under five
    sites) or that qhull leaves vertices out of uses the KD-tree alone: exact too, slower.
    """

    GRID_CELLS = 48  # along the longest side of the box around the model

    def __init__(self, x: Array) -> None:
        sites, site_of = np.unique(x, axis=0, return_inverse=True)
        # Sites in Morton (Z-curve) order: Delaunay neighbours lie close in memory.
        order = _morton_order(sites)
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        self.sites = np.ascontiguousarray(sites[order])
        # The vertices (ADI's queries) in the same order, so consecutive queries read nearby
        # memory; ADI is a mean, the order of its terms is free.
        site_of = rank[site_of.ravel()]
        by_site = np.argsort(site_of, kind="stable")
        self.x = np.ascontiguousarray(x[by_site])
        self.site_of = np.ascontiguousarray(site_of[by_site], dtype=np.int64)
        self.tree = cKDTree(self.sites)
        self.graph: tuple[NDArray[np.int32], NDArray[np.int32]] | None = None
        if len(self.sites) >= 5:
            from scipy.spatial import Delaunay, QhullError
            try:
                tri = Delaunay(self.sites)
                if len(tri.coplanar) == 0:
                    self.graph = tuple(np.ascontiguousarray(a, dtype=np.int32)
                                       for a in tri.vertex_neighbor_vertices)
            except (QhullError, ValueError):
                pass
        if self.graph is None:
            return
        # Each site's neighbours nearest first, with their distances: a scan stops early.
        indptr, indices = self.graph
        row = np.repeat(np.arange(len(self.sites)), np.diff(indptr))
        length = np.linalg.norm(self.sites[indices] - self.sites[row], axis=1)
        order = np.lexsort((length, row))
        self.graph = (indptr, np.ascontiguousarray(indices[order]))
        self.length2 = np.ascontiguousarray(length[order] ** 2)
        first, next_length2 = kernels.first_neighbours(*self.graph, self.length2)
        # The walk's rows (sites, nearest distances, tables) as float64 and as uint32.
        self.rows, words = kernels.walk_sites(self.sites, self.length2[indptr[:-1]], first)
        self.table = (words, next_length2)
        lo, hi = self.sites.min(0), self.sites.max(0)
        margin = 0.25 * float(np.linalg.norm(hi - lo))
        lo, hi = lo - margin, hi + margin
        h = float((hi - lo).max()) / self.GRID_CELLS
        shape = np.maximum(1, np.ceil((hi - lo) / h).astype(int))
        centres = np.stack(np.meshgrid(*[lo[k] + h * (np.arange(shape[k]) + 0.5) for k in range(3)],
                                       indexing="ij"), axis=-1).reshape(-1, 3)
        self.grid = np.ascontiguousarray(self.tree.query(centres)[1].reshape(tuple(shape)),
                                         dtype=np.int32)
        self.lo, self.inv_h = np.ascontiguousarray(lo), 1.0 / h


def adi(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
        pts: ArrayLike | ModelPoints) -> float:
    """ADI (mm): mean distance from each GT-posed point to the nearest estimate-posed point."""
    m = model_points(pts)
    # In the estimate's model frame, y = R_e^-1 (R_g x + t_g - t_e), the camera distance to a
    # site s is |R_e (s - y)|: Euclidean up to the ratio kappa of R_e's singular values.
    # One compiled call (~40 us of numpy calls otherwise); the poses go to it as given when
    # they are float arrays, else (or when it refuses them) after the checks that name what is
    # wrong.
    M, b = np.empty((3, 3)), np.empty(3)
    R_e, t_e, R_g, t_g = R_est, t_est, R_gt, t_gt
    kappa = kernels.BAD_POSE
    if _float_arrays(R_e, t_e, R_g, t_g):
        kappa = kernels.adi_frame(R_e, t_e, R_g, t_g, M, b)
    if kappa == kernels.BAD_POSE:
        R_e, t_e = _rot(R_est, "R_est"), _vec(t_est, "t_est")
        R_g, t_g = _rot(R_gt, "R_gt"), _vec(t_gt, "t_gt")
        kappa = kernels.adi_frame(R_e, t_e, R_g, t_g, M, b)
    if kappa == kernels.SINGULAR:
        sigma = np.linalg.svd(R_e, compute_uv=False)
        raise InputError(f"R_est is singular (singular values {sigma.tolist()})")
    slack = 1e-9 * (m.extent + float(np.abs(b).max()) + 1.0)  # >> round-off of y (mm)
    s = m.sites
    if s.graph is not None:
        total, unsure, chosen = kernels.adi_sum(
            s.x, s.site_of, s.rows, *s.graph, s.length2, *s.table, s.grid, s.lo, s.inv_h,
            M, b, R_e, t_e, R_g, t_g, kappa, slack)
    else:
        y = s.x @ M.T + b
        k = min(2, len(s.sites))
        dist, idx = s.tree.query(y, k=k)
        dist, idx = dist.reshape(len(y), k), idx.reshape(len(y), k)
        chosen = idx[:, 0]
        total = float(np.sum(np.linalg.norm(s.sites[chosen] @ R_e.T - s.x @ R_g.T + (t_e - t_g),
                                            axis=1)))
        sure = dist[:, -1] > kappa * dist[:, 0] + slack if k == 2 else np.ones(len(y), bool)
        unsure = np.flatnonzero(~sure)
        chosen = chosen[unsure]
    if len(unsure):
        # Two sites about as near in the model frame: settle in the camera frame among every
        # site that can be the camera-frame nearest (within kappa of the model-frame nearest).
        x = s.x[unsure]
        y, gap = x @ M.T + b, x @ R_g.T - (t_e - t_g)  # camera distance: |R_e s - gap|
        counted = np.linalg.norm(s.sites[chosen] @ R_e.T - gap, axis=1)
        radius = kappa * np.linalg.norm(s.sites[chosen] - y, axis=1) + 2.0 * slack
        for k, near in enumerate(s.tree.query_ball_point(y, radius)):
            best = np.min(np.linalg.norm(s.sites[near] @ R_e.T - gap[k], axis=1))
            total += float(best) - float(counted[k])
    return float(total / len(m))


def is_symmetric(info: Any) -> bool:
    """True when models_info lists any discrete or continuous symmetry for the object."""
    flag = getattr(info, "is_symmetric", None)
    if flag is not None:
        return bool(flag() if callable(flag) else flag)
    disc = getattr(info, "symmetries_discrete", None)
    return bool((disc is not None and len(disc) > 0) or getattr(info, "symmetries_continuous", ()))


def add_s(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
          pts: ArrayLike | ModelPoints, info: Any) -> float:
    """ADD(-S) (mm): ADI for an object with any symmetry, ADD otherwise."""
    metric = adi if is_symmetric(info) else add
    return metric(R_est, t_est, R_gt, t_gt, pts)


# ----------------------------------------------- min over symmetries of a max over vertices
#
# MSSD and MSPD are ``min_s max_x e_s(x)``. Evaluating every (vertex, symmetry) pair costs
# N x S (20 000 x 630 in the benchmark); branch and bound finds the few symmetries that can
# be the minimum from a few hundred probe vertices for every symmetry plus all vertices for
# a handful, and the metric re-measures just those directly.

_PROBE_DIRECTIONS = 256


def _sphere_directions(n: int) -> Array:
    """n unit vectors spread evenly over the sphere (Fibonacci lattice), deterministic."""
    z = 1.0 - (2.0 * np.arange(n) + 1.0) / n
    a = np.pi * (3.0 - np.sqrt(5.0)) * np.arange(n)
    r = np.sqrt(1.0 - z * z)
    return np.c_[r * np.cos(a), r * np.sin(a), z]


def _probe_vertices(x: Array) -> NDArray[np.intp]:
    """Indices of the model's extreme vertices along 256 directions (once per model).

    Each is a vertex of the convex hull, and together they sample the hull evenly by facet
    orientation. The max of a convex per-vertex error (MSSD's) lies on a hull vertex, so the
    max over these is close to the full max (exactness needs only that they are a subset).
    Unlike a qhull hull this needs no fallback for flat or degenerate models and stays small
    for models whose hull holds most vertices (a finely sampled cylinder).
    """
    return np.unique(np.argmax(_sphere_directions(_PROBE_DIRECTIONS) @ x.T, axis=1))


# max_sq(rows, s): per symmetry in s the max over the rows of its squared error.
MaxSq = Callable[[tuple[Array, ...], NDArray[np.intp]], Array]


# Up to this many symmetries MSSD/MSPD measure each directly; the bound costs more than it saves.
_DIRECT_SYMMETRIES = 16

# OpenBLAS runs a product of fewer multiply-adds than this on one thread; the search keeps
# its products below it, since a threaded product stalls while the other core is busy.
_ONE_THREAD_PRODUCT = 1 << 18


def _max_in_row_blocks(max_sq: MaxSq, rows: tuple[Array, ...], s: NDArray[np.intp]) -> Array:
    """``max_sq(rows, s)`` as the max over blocks of rows, each a small (one-thread) product."""
    block = max(2, _ONE_THREAD_PRODUCT // (24 * len(s)))  # 24 >= columns of the row terms
    return np.max([max_sq(tuple(r[i:i + block] for r in rows), s)
                   for i in range(0, len(rows[0]), block)], axis=0)


def _candidate_symmetries(max_sq: MaxSq, rows: tuple[Array, ...], n_sym: int,
                          probe: NDArray[np.intp], scale: float) -> NDArray[np.intp]:
    """The symmetries that can be ``argmin_s M_s``, ``M_s = max_sq(rows, [s])`` (max over all rows).

    ``rows`` are per-vertex arrays; ``max_sq(rows, s)`` gives the max over those rows for each
    symmetry in s, from an expanded square whose round-off is ~1e-14 of the squared operand
    size ``scale``. Exact branch and bound: the max over the probe vertices L_s <= M_s, so a
    symmetry with L_s above the best M found so far (plus a margin ``1e-9 (best + scale)``
    for that round-off) cannot be the minimum and is never evaluated on all vertices.
    Symmetries are tried in increasing L_s, the best first, so usually one or two are. What
    is returned is every evaluated symmetry within the margin of the best (usually one): the
    caller re-measures those directly, so the reported value carries no expansion round-off.
    """
    n_pts = len(rows[0])
    small = n_sym < 4 or 4 * len(probe) >= n_pts  # too small to gain anything
    lower = None if small else _max_in_row_blocks(max_sq, tuple(r[probe] for r in rows),
                                                  np.arange(n_sym))
    if lower is None or np.isnan(lower).any():  # NaN (0/0 at depth 0) has no order: all pairs
        values = max_sq(rows, np.arange(n_sym))
        best = np.nanmin(values) if not np.isnan(values).all() else np.inf
        return np.flatnonzero(values <= best + 1e-9 * (best + scale))
    order = np.argsort(lower, kind="stable")
    max_batch = max(2, _CHUNK_ELEMENTS // n_pts)  # bounds memory like _chunks
    best, done, tried, size = np.inf, 0, [], 1
    while done < n_sym and lower[order[done]] <= best + 1e-9 * (best + scale):
        batch = order[done:done + size]
        batch = batch[lower[batch] <= best + 1e-9 * (best + scale)]
        values = _max_in_row_blocks(max_sq, rows, batch)
        tried += zip(values.tolist(), batch.tolist())
        if not np.isnan(values).all():
            best = min(best, float(np.nanmin(values)))
        done, size = done + size, min(2 * size, max_batch)
    return np.array(sorted(s for v, s in tried if v <= best + 1e-9 * (best + scale)), dtype=np.intp)


# --------------------------------------------------------------------------- MSSD, MSPD

def _sq_dist_rows(P: Array, x: Array) -> tuple[Array, Array]:
    """Per-vertex terms of ``_max_sq_dist``: F (N, 21) and |P|^2 (N,)."""
    F = np.empty((len(x), 21))
    F[:, :3], F[:, 12:15] = x, P
    np.einsum("ni,nj->nij", P, x, out=F[:, 3:12].reshape(-1, 3, 3))  # P x^T, into a view of F
    F[:, 15:18] = x * x
    F[:, 18], F[:, 19], F[:, 20] = x[:, 0] * x[:, 1], x[:, 0] * x[:, 2], x[:, 1] * x[:, 2]
    return F, np.sum(P * P, axis=1)


def _max_sq_dist(F: Array, base: Array, A: Array, c: Array) -> Array:
    """``max_x |P_x - (A_s x + c_s)|^2`` per map s (S,), A_s any 3x3 matrix (not only rotations).

    Expands the square so one matrix product per chunk gives all (vertex, map) pairs:
    |P - A x - c|^2 = |P|^2 + x^T (A^T A) x + |c|^2 + 2 x.(A^T c) - 2 vec(P x^T).vec(A) - 2 P.c
    """
    out = np.empty(len(A))
    for s in _chunks(len(A), len(F)):
        a, t = A[s], c[s]
        G = np.einsum("sji,sjk->sik", a, a)  # A^T A: the identity only for an exact rotation
        W = np.concatenate([2.0 * np.einsum("sji,sj->si", a, t), -2.0 * a.reshape(-1, 9),
                            -2.0 * t, G[:, [0, 1, 2], [0, 1, 2]],
                            2.0 * G[:, [0, 0, 1], [1, 2, 2]]], axis=1)  # (c, 21)
        d2 = F @ W.T
        d2 += base[:, None]
        d2 += np.sum(t * t, axis=1)[None, :]
        out[s] = d2.max(axis=0)
    return out


def mssd(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
         pts: ArrayLike | ModelPoints, syms: Symmetries) -> float:
    """MSSD (mm), paper eq. 7: ``min_S max_x |T_est x - T_gt S x|``, in the camera frame."""
    m, (Rs, ts) = model_points(pts).hull, _syms(syms)  # the max is on a hull vertex
    if len(Rs) <= _DIRECT_SYMMETRIES:
        return _one_pose(kernels.mssd_one, m.xT, (R_est, t_est, R_gt, t_gt), (Rs, ts))
    R_e, t_e = _rot(R_est, "R_est"), _vec(t_est, "t_est")
    R_g, t_g = _rot(R_gt, "R_gt"), _vec(t_gt, "t_gt")
    x = m.x
    A, c = R_g @ Rs, ts @ R_g.T + t_g  # the GT pose under each symmetry: x -> A_s x + c_s
    # Both sides shifted by -t_gt (distances unchanged) so the expansion works with
    # model-sized numbers: P = R_e x + t_e - t_g against A_s x + (c_s - t_g).
    P = x @ R_e.T + (t_e - t_g)
    c0 = c - t_g
    scale = (np.abs(P).max() + 2.0 * m.extent + np.abs(c0).max()) ** 2
    cand = _candidate_symmetries(lambda rows, s: _max_sq_dist(*rows, A[s], c0[s]),
                                 _sq_dist_rows(P, x), len(Rs), m.probe, scale)
    return _mssd_direct(m, R_e, t_e, A[cand], c[cand])


def _mssd_direct(m: ModelPoints, R_e: Array, t_e: Array, A: Array, c: Array) -> float:
    """``min_s max_x |R_e x + t_e - (A_s x + c_s)|`` over the given maps, as defined: one
    compiled pass per map (the same kernel as for a batch of poses)."""
    out = np.empty(1)
    kernels.mssd_many(m.xT, np.ascontiguousarray((R_e - A)[None]),
                      np.ascontiguousarray((t_e - c)[None]), out)
    return float(out[0])


def _camera(K: ArrayLike) -> Array:
    K = _finite(K, (3, 3), "camera matrix K")
    (fx, _, _), (_, fy, _), (k20, k21, k22) = K.tolist()  # Python floats: faster to compare
    if not (fx > 0 and fy > 0 and abs(k20) <= 1e-8 and abs(k21) <= 1e-8
            and abs(k22 - 1.0) <= 1e-8):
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


def _max_sq_proj_dist(xh: Array, Au: Array, Av: Array, M: Array) -> Array:
    """``max_x |uv_est_x - pi(M_s x)|^2`` for every 3x4 projection M_s = K [R_gt R_s | R_gt t_s + t_gt].

    With rows (a, b, c) of M_s and x~ = (x, 1): u_s - u_est = (a.x~ - u_est c.x~) / c.x~, so
    numerators and depths for a chunk of symmetries are three matrix products, no loop.
    """
    out = np.empty(len(M))
    for s in _chunks(len(M), len(xh)):
        m = M[s]
        num_u = Au @ np.concatenate([m[:, 0], m[:, 2]], axis=1).T  # (N, c)
        num_v = Av @ np.concatenate([m[:, 1], m[:, 2]], axis=1).T
        depth = xh @ m[:, 2].T
        num_u *= num_u
        num_v *= num_v
        num_u += num_v
        num_u /= depth * depth
        out[s] = num_u.max(axis=0)
    return out


def mspd(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
         pts: ArrayLike | ModelPoints, syms: Symmetries, K: ArrayLike) -> float:
    """MSPD (px), paper eq. 8: ``min_S max_x |pi(T_est x) - pi(T_gt S x)|`` with intrinsics K."""
    m, (Rs, ts) = model_points(pts), _syms(syms)
    if len(Rs) <= _DIRECT_SYMMETRIES:
        pr = m.projection
        return _one_pose(kernels.mspd_one, pr.xT, (R_est, t_est, R_gt, t_gt),
                         (Rs, ts, *pr.arrays), K)
    K = _camera(K)
    R_e, t_e = _rot(R_est, "R_est"), _vec(t_est, "t_est")
    R_g, t_g = _rot(R_gt, "R_gt"), _vec(t_gt, "t_gt")
    x = m.x
    # Per symmetry the GT-side projection matrix K [R_g R_s | R_g t_s + t_g], (S, 3, 4).
    A, c = R_g @ Rs, ts @ R_g.T + t_g
    M = K @ np.concatenate([A, c[:, :, None]], axis=2)
    P_e = K @ np.concatenate([R_e, t_e[:, None]], axis=1)
    uv_est = _project(K, x @ R_e.T + t_e)
    cand = _candidate_symmetries(lambda rows, s: _max_sq_proj_dist(*rows, M[s]),
                                 _proj_rows(uv_est, x), len(M), m.probe,
                                 float(np.abs(uv_est).max()) ** 2)
    if len(cand) == 0:  # every symmetry puts a vertex at depth 0: the error is undefined
        raise InputError("MSPD is undefined: the GT pose puts model points in the camera plane")
    return _mspd_direct(m, P_e, M[cand])


def _mspd_direct(m: ModelPoints, P_e: Array, M: Array) -> float:
    """``min_s max_x |pi(P_e x~) - pi(M_s x~)|`` over the given 3x4 projections, as defined
    (the worst vertex found in one compiled pass, then measured by projecting)."""
    out, pr = np.empty(1), m.projection
    kernels.mspd_many(pr.xT, np.ascontiguousarray(P_e[None]), np.ascontiguousarray(M[None]),
                      *pr.arrays, out)
    return float(out[0])


# --------------------------------------------------------------------------- many poses

def surface_errors(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
                   pts: ArrayLike | ModelPoints, info: Any, K: ArrayLike,
                   syms: Symmetries | None = None,
                   keys: tuple[str, ...] = ("add_s_mm", "mssd_mm", "mspd_px")) -> dict[str, Array]:
    """ADD(-S), MSSD and MSPD (or those in ``keys``) of P poses of one object at once: (P, 3, 3)
    rotations, (P, 3) translations, K (3, 3) or one per pose (P, 3, 3); arrays (P,) keyed as
    in the table.

    The same values as the one-pose functions, with the checks done once for the batch and,
    up to 16 symmetries, every pose in one compiled call per metric (what a whole submission
    needs: the per-call costs would otherwise dominate a small model's metrics).
    """
    m = model_points(pts)
    R_e, t_e = _finite(R_est, (None, 3, 3), "R_est"), _finite(t_est, (None, 3), "t_est")
    R_g, t_g = _finite(R_gt, (None, 3, 3), "R_gt"), _finite(t_gt, (None, 3), "t_gt")
    n = len(R_e)
    if not (len(t_e) == len(R_g) == len(t_g) == n):
        raise InputError(f"pose arrays disagree in length: {len(R_e)}, {len(t_e)}, {len(R_g)}, "
                         f"{len(t_g)}")
    if np.shape(K) == (3, 3):
        Ks = np.broadcast_to(_camera(K), (n, 3, 3))
    else:
        Ks = _finite(K, (None, 3, 3), "camera matrices K")
        if len(Ks) != n:
            raise InputError(f"{len(Ks)} camera matrices for {n} poses")
        for k in Ks:
            _camera(k)
    Rs, ts = _syms(syms if syms is not None else symmetry_transformations(info))
    out: dict[str, Array] = {}
    if "add_s_mm" in keys and is_symmetric(info):
        out["add_s_mm"] = np.array([adi(R_e[k], t_e[k], R_g[k], t_g[k], m) for k in range(n)])
    elif "add_s_mm" in keys:
        out["add_s_mm"] = np.empty(n)
        kernels.add_sums(m.xT, *(np.ascontiguousarray(a) for a in (R_e, t_e, R_g, t_g)),
                         out["add_s_mm"])
        out["add_s_mm"] /= len(m)
    if len(Rs) > _DIRECT_SYMMETRIES or n == 0:  # the branch and bound, pose by pose
        if "mssd_mm" in keys:
            out["mssd_mm"] = np.array([mssd(R_e[k], t_e[k], R_g[k], t_g[k], m, (Rs, ts))
                                       for k in range(n)])
        if "mspd_px" in keys:
            out["mspd_px"] = np.array([mspd(R_e[k], t_e[k], R_g[k], t_g[k], m, (Rs, ts), Ks[k])
                                       for k in range(n)])
        return out
    A = np.einsum("pij,sjk->psik", R_g, Rs)  # GT pose k under symmetry s: A x + c
    c = np.einsum("pij,sj->psi", R_g, ts) + t_g[:, None, :]
    if "mssd_mm" in keys:
        h = m.hull
        out["mssd_mm"] = np.empty(n)
        kernels.mssd_many(h.xT, np.ascontiguousarray(R_e[:, None] - A),
                          np.ascontiguousarray(t_e[:, None] - c), out["mssd_mm"])
    if "mspd_px" in keys:
        P_e = np.ascontiguousarray(Ks @ np.concatenate([R_e, t_e[:, :, None]], axis=2))
        P_g = np.ascontiguousarray(np.einsum("pij,psjk->psik", Ks,
                                             np.concatenate([A, c[..., None]], axis=3)))
        out["mspd_px"], pr = np.empty(n), m.projection
        kernels.mspd_many(pr.xT, P_e, P_g, *pr.arrays, out["mspd_px"])
    return out


# --------------------------------------------------------------------------- all at once

METRIC_KEYS = ("re_deg", "te_mm", "te_view_mm", "add_s_mm", "mssd_mm", "mspd_px")


def pose_errors(R_est: ArrayLike, t_est: ArrayLike, R_gt: ArrayLike, t_gt: ArrayLike,
                info: Any, pts: ArrayLike | ModelPoints, K: ArrayLike,
                syms: Symmetries | None = None) -> dict[str, float]:
    """Every metric of one estimate against its GT instance, keyed as in the trials table."""
    pts = model_points(pts)  # checked once for all four surface metrics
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


class MetricsEngine:
    """Pose errors of a dataset's pose pairs, each object's model data loaded once
    (``dataset``: a grasp_eval_core.bop.BopDataset; None gives no errors)."""

    def __init__(self, dataset: Any | None) -> None:
        self.dataset = dataset
        self._models: dict[int, tuple[Any, np.ndarray, Any]] = {}

    def errors(self, pair: Any, K: np.ndarray) -> dict[str, float]:
        """Every metric of one pose pair (a trials.PosePair) with the image's intrinsics."""
        if self.dataset is None:
            return {}
        if pair.obj_id not in self._models:
            info = self.dataset.models_info[pair.obj_id]
            self._models[pair.obj_id] = (info, self.dataset.model_points(pair.obj_id),
                                         symmetry_transformations(info))
        info, pts, syms = self._models[pair.obj_id]
        return pose_errors(pair.est_R, pair.est_t, pair.gt_R, pair.gt_t, info, pts, K, syms)
