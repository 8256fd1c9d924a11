"""Reference implementations of the surface-distance metrics: the definitions, computed plainly.

Each function follows the BOP toolkit's definition and its way of computing it, on the
poses exactly as given (no re-orthonormalisation, no change of frame): both point sets
posed in the camera frame as ``R x + t``, one symmetry at a time for MSSD/MSPD, and for ADI
a KD-tree built on the estimate-posed points of every call. They are the oracles of the
tests and the "reference" column of ``bench metrics``; :mod:`metrics_node.pose_error` must
give the same values to 1e-9 relative.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

Array = NDArray[np.float64]


def _posed(R: Array, t: Array, pts: Array) -> Array:
    """Model points posed in the camera frame, ``(R x + t)`` for every row x."""
    return (np.asarray(R, float).reshape(3, 3).dot(pts.T) + np.asarray(t, float).reshape(3, 1)).T


def _projected(K: Array, R: Array, t: Array, pts: Array) -> Array:
    h = np.asarray(K, float).dot(_posed(R, t, pts).T)
    return (h[:2] / h[2]).T


def add(R_e: Array, t_e: Array, R_g: Array, t_g: Array, pts: Array) -> float:
    return float(np.linalg.norm(_posed(R_e, t_e, pts) - _posed(R_g, t_g, pts), axis=1).mean())


def adi(R_e: Array, t_e: Array, R_g: Array, t_g: Array, pts: Array) -> float:
    nearest, _ = cKDTree(_posed(R_e, t_e, pts)).query(_posed(R_g, t_g, pts), k=1)
    return float(nearest.mean())


def _gt_under_symmetries(R_g: Array, t_g: Array, syms: tuple[Array, Array]):
    R_g, t_g = np.asarray(R_g, float).reshape(3, 3), np.asarray(t_g, float).reshape(3)
    for R_s, t_s in zip(*syms):
        yield R_g.dot(R_s), R_g.dot(t_s) + t_g


def mssd(R_e: Array, t_e: Array, R_g: Array, t_g: Array, pts: Array,
         syms: tuple[Array, Array]) -> float:
    est = _posed(R_e, t_e, pts)
    return min(float(np.linalg.norm(est - _posed(R, t, pts), axis=1).max())
               for R, t in _gt_under_symmetries(R_g, t_g, syms))


def mspd(R_e: Array, t_e: Array, R_g: Array, t_g: Array, pts: Array,
         syms: tuple[Array, Array], K: Array) -> float:
    est = _projected(K, R_e, t_e, pts)
    return min(float(np.linalg.norm(est - _projected(K, R, t, pts), axis=1).max())
               for R, t in _gt_under_symmetries(R_g, t_g, syms))
