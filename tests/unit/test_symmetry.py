"""Symmetry sets: sizes, identity first, group structure, offsets, caching, bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from metrics_node.symmetry import continuous_steps, symmetry_transformations
from grasp_eval_core.bop import ModelInfo
from grasp_eval_core.errors import InputError


def info(obj_id: int = 1, disc=None, cont=()) -> ModelInfo:
    return ModelInfo(obj_id=obj_id, diameter_mm=100.0, min_mm=np.full(3, -50.0),
                     size_mm=np.full(3, 100.0),
                     symmetries_discrete=np.zeros((0, 4, 4)) if disc is None else np.asarray(disc),
                     symmetries_continuous=tuple((np.asarray(a, float), np.asarray(o, float))
                                                 for a, o in cont))


def flip_z(offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """180 deg about the z axis through ``offset`` as a models_info 4x4 (mm)."""
    R = np.diag([-1.0, -1.0, 1.0])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(offset) - R @ np.asarray(offset)
    return T


def test_step_count_matches_bop_default():
    assert continuous_steps(0.01) == math.ceil(math.pi / 0.01) == 315
    with pytest.raises(InputError):
        continuous_steps(0.0)


def test_no_symmetry_is_identity_only():
    R, t = symmetry_transformations(info(obj_id=101))
    assert R.shape == (1, 3, 3) and t.shape == (1, 3)
    assert np.array_equal(R[0], np.eye(3)) and np.array_equal(t[0], np.zeros(3))


def test_discrete_set_keeps_file_translation_in_mm():
    T = flip_z(offset=(4.0, -2.0, 0.0))
    R, t = symmetry_transformations(info(obj_id=102, disc=[T]))
    assert R.shape == (2, 3, 3)
    assert np.allclose(R[1], T[:3, :3]) and np.allclose(t[1], [8.0, -4.0, 0.0])


def test_continuous_set_size_and_angles():
    R, t = symmetry_transformations(info(obj_id=103, cont=[((0, 0, 1), (0, 0, 0))]))
    assert R.shape == (315, 3, 3)
    angles = np.sort(np.degrees(Rotation.from_matrix(R).magnitude()))
    step = 360.0 / 315
    assert angles[0] == pytest.approx(0.0, abs=1e-9)
    # Every rotation is about z and the angles are the multiples of 360/315 deg, each twice
    # (k and 315-k give the same magnitude) except the identity.
    assert np.allclose(Rotation.from_matrix(R[1:]).as_rotvec()[:, :2], 0.0, atol=1e-12)
    assert angles[-1] == pytest.approx(157 * step, abs=1e-9)


def test_continuous_combined_with_discrete_has_product_size_and_is_closed():
    sym = info(obj_id=104, disc=[np.diag([1.0, -1.0, -1.0, 1.0])],  # end-for-end flip about x
               cont=[((0, 0, 1), (0, 0, 0))])
    R, t = symmetry_transformations(sym)
    assert R.shape == (630, 3, 3) and t.shape == (630, 3)
    assert np.allclose(R[0], np.eye(3)) and np.allclose(t[0], 0.0)
    assert np.allclose(np.linalg.det(R), 1.0)
    # Closed under composition: the product of two members is (numerically) a member.
    prod = R[7] @ R[400]
    assert np.min(np.abs(R - prod).reshape(len(R), -1).max(axis=1)) < 1e-9


def test_continuous_offset_moves_the_axis():
    o = np.array([5.0, -3.0, 0.0])
    R, t = symmetry_transformations(info(obj_id=105, cont=[((0, 0, 2.0), o)]))  # unnormalised axis
    # A point on the axis is fixed by every symmetry: R o + t = o.
    assert np.allclose(np.einsum("sij,j->si", R, o) + t, o)
    assert not np.allclose(t[1:], 0.0)


def test_cached_per_model_and_read_only():
    m = info(obj_id=106, cont=[((1, 0, 0), (0, 0, 0))])
    a = symmetry_transformations(m)
    b = symmetry_transformations(info(obj_id=106, cont=[((1, 0, 0), (0, 0, 0))]))
    assert a[0] is b[0]
    with pytest.raises(ValueError):
        a[0][0, 0, 0] = 2.0
    assert symmetry_transformations(m, 0.1)[0].shape == (32, 3, 3)


def test_bad_symmetry_data_is_an_input_error():
    with pytest.raises(InputError, match="object 107"):
        symmetry_transformations(info(obj_id=107, cont=[((0, 0, 0), (0, 0, 0))]))
    with pytest.raises(InputError, match="object 108"):
        symmetry_transformations(info(obj_id=108, disc=[np.full((4, 4), np.nan)]))
