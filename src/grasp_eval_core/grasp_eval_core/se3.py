"""Rigid transforms as 4x4 homogeneous matrices (SI units: metres, radians).

The one place for SE(3) helpers; the simulator and the metrics import them from here.
Poses are "A-from-B" matrices: ``x_A = T_AB @ x_B``. Rotations go through scipy.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

Mat4 = NDArray[np.float64]
# Units: topics and the simulator are SI, tables and CSVs mm and deg. One definition each.
MM = 1e-3                   # metres per millimetre
DEG = float(np.pi / 180.0)  # radians per degree


def make_T(R: ArrayLike, t: ArrayLike) -> Mat4:
    """Homogeneous transform from a 3x3 rotation and a translation."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=float).reshape(3, 3)
    T[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return T


def inv_T(T: ArrayLike) -> Mat4:
    """Inverse of a rigid transform (no general matrix inverse: R^T, -R^T t).

    Only for exact rotations; a pose read from a file goes through :func:`rigid` first.
    """
    T = np.asarray(T, dtype=float)
    R, t = T[:3, :3], T[:3, 3]
    return make_T(R.T, -R.T @ t)


def T_from_pos_quat_xyzw(pos: ArrayLike, quat_xyzw: ArrayLike) -> Mat4:
    """Transform from a position and a ROS-ordered (x, y, z, w) quaternion."""
    return make_T(Rotation.from_quat(np.asarray(quat_xyzw, dtype=float)).as_matrix(), pos)


def pos_quat_xyzw(T: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Position and ROS-ordered (x, y, z, w) unit quaternion of a transform."""
    T = np.asarray(T, dtype=float)
    return T[:3, 3].copy(), Rotation.from_matrix(T[:3, :3]).as_quat()


def rotation_angle(R: ArrayLike) -> float:
    """Angle (rad) of a rotation matrix, robust to round-off at 0 and pi."""
    R = np.asarray(R, dtype=float)
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def orthonormalize(R: ArrayLike) -> NDArray[np.float64]:
    """Nearest rotation matrix (SVD projection), keeping det = +1."""
    U, _, Vt = np.linalg.svd(np.asarray(R, dtype=float).reshape(3, 3))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def rotation_deviation(R: ArrayLike) -> float:
    """max |R R^T - I|: how far a 3x3 matrix is from orthonormal."""
    R = np.asarray(R, dtype=float).reshape(3, 3)
    return float(np.abs(R @ R.T - np.eye(3)).max())


# How far from orthonormal a ground-truth rotation may be: real annotations are off by up to
# ~1e-2 (LM-O 9.6e-3). The dataset reader, the published-data reader and a trial accept it.
GT_ORTHO_TOL = 2e-2


def rotation_problem(R: ArrayLike, tol: float) -> str | None:
    """Why ``R`` is not a rotation within ``tol`` (None when it is): off orthonormal by more
    than ``tol``, or a reflection. The one near-rotation check of every reader of poses
    (results files have a faster one of their own, ``results._rotation``)."""
    dev, det = rotation_deviation(R), float(np.linalg.det(np.asarray(R, dtype=float).reshape(3, 3)))
    if dev > tol or det <= 0:
        return f"max |R R^T - I| = {dev:.3g}, det = {det:.3f}"
    return None


def rigid(T: ArrayLike, tol: float = 1e-9) -> Mat4:
    """``T`` with its rotation block projected onto SO(3) when it is off by more than ``tol``.

    Real GT annotations store rotations orthonormal only to ~1e-2 (LM-O); a grasp plan is a
    rigid motion, so the simulator takes the nearest rotation of such a pose. Exact
    rotations (within ``tol``) come back unchanged, bit for bit.
    """
    T = np.asarray(T, dtype=float)
    R = T[:3, :3]
    if rotation_deviation(R) <= tol:
        return T
    return make_T(orthonormalize(R), T[:3, 3])
