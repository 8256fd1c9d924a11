"""Pose-error metrics: hand-computable cases, properties, and an oracle per-symmetry loop."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from metrics_node import kernels
from metrics_node import pose_error as pe
from metrics_node import reference as ref
from metrics_node.symmetry import symmetry_transformations
from grasp_eval_core.bop import ModelInfo
from grasp_eval_core.errors import InputError

K = np.array([[1066.8, 0.0, 312.99], [0.0, 1067.5, 241.31], [0.0, 0.0, 1.0]])
T_GT = np.array([30.0, -20.0, 700.0])
OFFSET = np.array([5.0, -3.0, 0.0])  # symmetry axes not through the model origin


def info(obj_id, disc=None, cont=()) -> ModelInfo:
    return ModelInfo(obj_id=obj_id, diameter_mm=120.0, min_mm=np.full(3, -60.0),
                     size_mm=np.full(3, 120.0),
                     symmetries_discrete=np.zeros((0, 4, 4)) if disc is None else np.asarray(disc),
                     symmetries_continuous=tuple((np.asarray(a, float), np.asarray(o, float))
                                                 for a, o in cont))


def flip_z_about_offset() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.diag([-1.0, -1.0, 1.0])
    T[:3, 3] = OFFSET - T[:3, :3] @ OFFSET
    return T


RNG = np.random.default_rng(7)
# Asymmetric: an irregular blob.
PTS_ASYM = RNG.normal(size=(300, 3)) * [40.0, 25.0, 15.0] + [3.0, 1.0, -2.0]
# Discretely symmetric (180 deg about z through OFFSET): points and their flipped copies.
_half = RNG.uniform(-1, 1, size=(150, 3)) * [50.0, 20.0, 30.0]
PTS_DISC = np.concatenate([_half, _half @ np.diag([-1.0, -1.0, 1.0]) + (OFFSET - np.diag([-1.0, -1.0, 1.0]) @ OFFSET)])
# Continuously symmetric about z through OFFSET: rings sampled at exactly the 315 steps, so the
# point set is mapped onto itself by every discretised symmetry.
_ang = 2 * np.pi * np.arange(315) / 315
PTS_CYL = np.concatenate([np.c_[r * np.cos(_ang + p), r * np.sin(_ang + p), np.full(315, z)] + OFFSET
                          for r, z, p in [(30.0, -40.0, 0.0), (30.0, 40.0, 0.0), (15.0, 0.0, 0.0)]])

ASYM = info(201)
DISC = info(202, disc=[flip_z_about_offset()])
CYL = info(203, cont=[((0, 0, 1), OFFSET)])


def test_zero_error_is_zero_for_every_metric():
    for model, pts in ((ASYM, PTS_ASYM), (DISC, PTS_DISC), (CYL, PTS_CYL)):
        R = Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix()
        errs = pe.pose_errors(R, T_GT, R, T_GT, model, pts, K)
        assert set(errs) == set(pe.METRIC_KEYS)
        for key, value in errs.items():
            # re_deg: the trace form (paper eq. 5) resolves ~2e-6 deg near zero.
            assert value == pytest.approx(0.0, abs=1e-5 if key == "re_deg" else 1e-9), key


def test_pure_10mm_shift():
    R = Rotation.from_rotvec([0.1, 0.5, -0.3]).as_matrix()
    shift = np.array([6.0, 0.0, 8.0])
    errs = pe.pose_errors(R, T_GT + shift, R, T_GT, ASYM, PTS_ASYM, K)
    assert errs["re_deg"] == pytest.approx(0.0, abs=1e-5)
    assert errs["te_mm"] == pytest.approx(10.0)
    assert errs["add_s_mm"] == pytest.approx(10.0)
    assert errs["mssd_mm"] == pytest.approx(10.0)
    ray = T_GT / np.linalg.norm(T_GT)
    assert errs["te_view_mm"] == pytest.approx(abs(shift @ ray))


def test_view_error_is_depth_error_on_the_optical_axis():
    assert pe.translation_error_view_mm([3.0, 4.0, 512.0], [0.0, 0.0, 500.0]) == pytest.approx(12.0)
    assert pe.translation_error_view_mm([3.0, 4.0, 488.0], [0.0, 0.0, 500.0]) == pytest.approx(12.0)
    with pytest.raises(InputError, match="viewing ray"):
        pe.translation_error_view_mm([1.0, 0.0, 0.0], [0.0, 0.0, 0.0])


def test_rotation_error_without_symmetry_is_the_geodesic_angle():
    R_gt = Rotation.from_rotvec([0.2, 0.1, -0.4]).as_matrix()
    R_est = Rotation.from_rotvec(np.radians(25.0) * np.array([0.0, 0.6, 0.8])).as_matrix() @ R_gt
    assert pe.rotation_error_deg(R_est, R_gt, ASYM) == pytest.approx(25.0)
    assert pe.rotation_error_deg(R_est, R_gt) == pytest.approx(25.0)
    small = Rotation.from_rotvec([1e-5, 0.0, 0.0]).as_matrix()  # trace form resolves ~1e-8 rad
    assert pe.rotation_error_deg(small, np.eye(3)) == pytest.approx(np.degrees(1e-5), rel=1e-5)


def test_discrete_rotation_error_applies_the_symmetry_to_the_estimate():
    # Paper eq. 5 as written, min_S angle(R_est S R_gt^T). With a flip that is not an exact
    # involution (as in real models_info files) it differs from comparing R_est with R_gt S.
    S = Rotation.from_rotvec(np.radians(179.0) * np.array([0.0, 0.0, 1.0])).as_matrix()
    T = np.eye(4)
    T[:3, :3] = S
    model = info(208, disc=[T])
    R_gt = Rotation.from_rotvec([0.2, 0.1, 0.3]).as_matrix()
    R_est = R_gt @ S.T  # the estimate is the GT under the inverse symmetry
    assert pe.rotation_error_deg(R_est, R_gt, model) == pytest.approx(0.0, abs=1e-5)
    assert pe.rotation_error_deg(R_gt @ S, R_gt, model) == pytest.approx(2.0)


def test_180_flip_of_discretely_symmetric_object_costs_nothing():
    R_gt = Rotation.from_rotvec([0.3, 0.2, -0.1]).as_matrix()
    S = flip_z_about_offset()
    R_est, t_est = R_gt @ S[:3, :3], R_gt @ S[:3, 3] + T_GT
    errs = pe.pose_errors(R_est, t_est, R_gt, T_GT, DISC, PTS_DISC, K)
    assert errs["re_deg"] == pytest.approx(0.0, abs=1e-5)
    assert errs["mssd_mm"] == pytest.approx(0.0, abs=1e-6)
    assert errs["mspd_px"] == pytest.approx(0.0, abs=1e-6)
    assert errs["add_s_mm"] == pytest.approx(0.0, abs=1e-6)  # ADI: the object has a symmetry
    # Without the symmetry the same estimate is a 180 deg error.
    assert pe.rotation_error_deg(R_est, R_gt, ASYM) == pytest.approx(180.0)


@pytest.mark.parametrize("angle_deg", [0.5, 37.0, 123.4, 181.7])
def test_rotation_about_continuous_axis_costs_nothing_within_discretisation(angle_deg):
    R_gt = Rotation.from_rotvec([0.2, -0.3, 0.1]).as_matrix()
    Rc = Rotation.from_rotvec(np.radians(angle_deg) * np.array([0.0, 0.0, 1.0])).as_matrix()
    R_est, t_est = R_gt @ Rc, R_gt @ (OFFSET - Rc @ OFFSET) + T_GT  # spin about the offset axis
    errs = pe.pose_errors(R_est, t_est, R_gt, T_GT, CYL, PTS_CYL, K)
    assert errs["re_deg"] == pytest.approx(0.0, abs=1e-6)
    # The nearest discretised symmetry is at most half a step (pi/315 rad) away; a point at
    # radius r then moves by at most 2 r sin(pi/630).
    bound = 2 * 30.0 * np.sin(np.pi / 630)
    assert errs["mssd_mm"] <= bound + 1e-9
    assert errs["add_s_mm"] <= bound + 1e-9


def test_continuous_rotation_error_is_axis_tilt():
    tilt = Rotation.from_rotvec(np.radians(12.0) * np.array([1.0, 0.0, 0.0])).as_matrix()
    spin = Rotation.from_rotvec(np.radians(70.0) * np.array([0.0, 0.0, 1.0])).as_matrix()
    assert pe.rotation_error_deg(tilt @ spin, np.eye(3), CYL) == pytest.approx(12.0)


def test_continuous_with_flip_accepts_the_upside_down_axis():
    cyl_flip = info(204, disc=[np.diag([1.0, -1.0, -1.0, 1.0])], cont=[((0, 0, 1), (0, 0, 0))])
    flip = np.diag([1.0, -1.0, -1.0])
    assert pe.rotation_error_deg(flip, np.eye(3), cyl_flip) == pytest.approx(0.0, abs=1e-9)
    assert pe.rotation_error_deg(flip, np.eye(3), info(205, cont=[((0, 0, 1), (0, 0, 0))])) \
        == pytest.approx(180.0)


def test_mspd_of_a_pure_image_plane_shift():
    # Shifting a fronto-parallel planar object sideways by d mm at depth Z moves every pixel
    # by fx d / Z (with fx = fy here).
    K_sq = np.array([[1000.0, 0.0, 320.0], [0.0, 1000.0, 240.0], [0.0, 0.0, 1.0]])
    plane = np.c_[RNG.uniform(-30, 30, size=(50, 2)), np.zeros(50)]
    t = np.array([0.0, 0.0, 500.0])
    syms = symmetry_transformations(ASYM)
    assert pe.mspd(np.eye(3), t + [5.0, 0, 0], np.eye(3), t, plane, syms, K_sq) == pytest.approx(10.0)


# --------------------------------------------------------------------------- oracle
# The plain camera-frame loops of the BOP toolkit's definitions (metrics_node.reference).

mssd_loop, mspd_loop = ref.mssd, ref.mspd


def test_vectorised_metrics_match_a_plain_per_symmetry_loop():
    rng = np.random.default_rng(3)
    model = info(206, disc=[flip_z_about_offset()], cont=[((0.2, 0.1, 1.0), OFFSET)])
    syms = symmetry_transformations(model)
    assert len(syms[0]) == 630
    pts = rng.normal(size=(700, 3)) * 30  # not symmetric: every symmetry gives a different value
    # Many points and few symmetries per chunk, so the chunk loop is exercised too.
    big = rng.normal(size=(40000, 3)) * 30
    for trial in range(4):
        R_g = Rotation.random(random_state=trial).as_matrix()
        R_e = Rotation.from_rotvec(rng.normal(size=3) * 0.2).as_matrix() @ R_g
        t_e = T_GT + rng.normal(size=3) * 10
        assert pe.mssd(R_e, t_e, R_g, T_GT, pts, syms) == pytest.approx(
            mssd_loop(R_e, t_e, R_g, T_GT, pts, syms), rel=1e-12, abs=1e-9)
        assert pe.mspd(R_e, t_e, R_g, T_GT, pts, syms, K) == pytest.approx(
            mspd_loop(R_e, t_e, R_g, T_GT, pts, syms, K), rel=1e-9, abs=1e-9)
    few = (syms[0][:60], syms[1][:60])
    assert pe.mssd(R_e, t_e, R_g, T_GT, big, few) == pytest.approx(
        mssd_loop(R_e, t_e, R_g, T_GT, big, few), rel=1e-12)
    assert pe.mspd(R_e, t_e, R_g, T_GT, big, few, K) == pytest.approx(
        mspd_loop(R_e, t_e, R_g, T_GT, big, few, K), rel=1e-9)


# --------------------------------------------------------------------------- properties

rotvecs = st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3)
shifts = st.lists(st.floats(-30.0, 30.0), min_size=3, max_size=3)


def _pose(rv, sh, R_g):
    return Rotation.from_rotvec(rv).as_matrix() @ R_g, T_GT + np.asarray(sh)


R_G = Rotation.from_rotvec([0.4, -0.1, 0.7]).as_matrix()


@settings(max_examples=40, deadline=None)
@given(rotvecs, shifts)
def test_adi_le_add_le_mssd_for_an_asymmetric_object(rv, sh):
    R_e, t_e = _pose(rv, sh, R_G)
    a_i = pe.adi(R_e, t_e, R_G, T_GT, PTS_ASYM)
    a_d = pe.add(R_e, t_e, R_G, T_GT, PTS_ASYM)
    m = pe.mssd(R_e, t_e, R_G, T_GT, PTS_ASYM, symmetry_transformations(ASYM))
    assert a_i <= a_d + 1e-9
    assert a_d <= m + 1e-9


@settings(max_examples=40, deadline=None)
@given(rotvecs, shifts)
def test_add_s_le_mssd_for_a_symmetric_point_set(rv, sh):
    # Holds when the points are mapped onto themselves by every symmetry (as built here).
    for model, pts in ((DISC, PTS_DISC), (CYL, PTS_CYL)):
        R_e, t_e = _pose(rv, sh, R_G)
        assert pe.add_s(R_e, t_e, R_G, T_GT, pts, model) <= \
            pe.mssd(R_e, t_e, R_G, T_GT, pts, symmetry_transformations(model)) + 1e-6


# The ring about the origin, read-only: the metrics prepare it (its nearest-site graph) once
# for all examples, as they do a model's points in the metrics node.
PTS_CYL_AT_ORIGIN = PTS_CYL - OFFSET
PTS_CYL_AT_ORIGIN.flags.writeable = False
MODEL_207 = info(207, disc=[np.diag([1.0, -1.0, -1.0, 1.0])], cont=[((0, 0, 1), (0, 0, 0))])


@settings(max_examples=25, deadline=None)
@given(rotvecs, shifts, st.integers(0, 629))
def test_errors_invariant_under_a_symmetry_applied_to_the_estimate(rv, sh, k):
    model = MODEL_207
    syms = symmetry_transformations(model)
    R_s, t_s = syms[0][k], syms[1][k]
    R_e, t_e = _pose(rv, sh, R_G)
    base = pe.pose_errors(R_e, t_e, R_G, T_GT, model, PTS_CYL_AT_ORIGIN, K, syms)
    moved = pe.pose_errors(R_e @ R_s, R_e @ t_s + t_e, R_G, T_GT, model, PTS_CYL_AT_ORIGIN, K, syms)
    for key in base:
        assert moved[key] == pytest.approx(base[key], rel=1e-6, abs=1e-6), key


# --------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("args, match", [
    ((np.eye(2), T_GT, np.eye(3), T_GT), "R_est must have shape 3x3"),
    ((np.eye(3), [1.0, 2.0], np.eye(3), T_GT), "t_est must have shape 3"),
    ((np.eye(3), [np.nan, 0.0, 1.0], np.eye(3), T_GT), "t_est contains NaN"),
    ((np.eye(3), T_GT, np.full((3, 3), np.inf), T_GT), "R_gt contains NaN or infinite"),
    ((np.eye(3), T_GT, np.eye(3), ["a", "b", "c"]), "t_gt is not numeric"),
])
def test_bad_poses_raise_input_error(args, match):
    with pytest.raises(InputError, match=match):
        pe.pose_errors(*args, ASYM, PTS_ASYM, K)


@pytest.mark.parametrize("bad", ["R_est", "t_est", "R_gt", "t_gt"])
@pytest.mark.parametrize("metric", ["add", "adi", "mssd", "mspd"])
def test_each_metric_names_a_non_finite_pose_input(metric, bad):
    # Float arrays of the right shapes take the fast path, whose finiteness check is in the
    # compiled kernels: a NaN or inf anywhere must still be named, not returned as a number.
    syms = symmetry_transformations(DISC)
    pose = {"R_est": np.eye(3), "t_est": T_GT.copy(), "R_gt": np.eye(3), "t_gt": T_GT + 1.0}
    pose[bad] = pose[bad].copy()
    pose[bad].flat[1] = np.nan if bad.startswith("t") else np.inf
    extra = {"add": (), "adi": (), "mssd": (syms,), "mspd": (syms, K)}[metric]
    with pytest.raises(InputError, match=f"{bad} contains NaN"):
        getattr(pe, metric)(*pose.values(), PTS_ASYM, *extra)


@pytest.mark.parametrize("metric", ["add", "mssd", "mspd"])
def test_float_arrays_of_wrong_shapes_are_named(metric):
    # Float arrays go to the compiled kernels as they are; those check the shapes.
    syms = symmetry_transformations(DISC)
    extra = {"add": (), "mssd": (syms,), "mspd": (syms, K)}[metric]
    fn = getattr(pe, metric)
    with pytest.raises(InputError, match="R_gt must have shape 3x3"):
        fn(np.eye(3), T_GT, np.eye(4), T_GT, PTS_ASYM, *extra)
    with pytest.raises(InputError, match="t_est must have shape 3"):
        fn(np.eye(3), np.r_[T_GT, 1.0], np.eye(3), T_GT, PTS_ASYM, *extra)
    if metric == "mspd":
        with pytest.raises(InputError, match="camera matrix K must have shape 3x3"):
            fn(np.eye(3), T_GT, np.eye(3), T_GT, PTS_ASYM, syms, np.eye(4))


def test_metrics_take_any_array_layout_of_a_pose():
    # A transposed (non-contiguous) or integer rotation and a 3x1 column translation give the
    # values of their contiguous float copies.
    syms = symmetry_transformations(DISC)
    R_e = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix()
    t_e = T_GT + np.array([3.0, -2.0, 5.0])
    for metric, extra in (("add", ()), ("adi", ()), ("mssd", (syms,)), ("mspd", (syms, K))):
        fn = getattr(pe, metric)
        plain = fn(R_e, t_e, np.eye(3), T_GT, PTS_ASYM, *extra)
        assert fn(np.ascontiguousarray(R_e.T).T, t_e[:, None], np.eye(3, dtype=int), T_GT,
                  PTS_ASYM, *extra) == pytest.approx(plain, rel=1e-15), metric
        assert fn(np.ascontiguousarray(R_e.T).T, t_e, np.eye(3), T_GT.astype(np.float32),
                  PTS_ASYM, *extra) == pytest.approx(plain, rel=1e-15), metric
    # Whatever the layout or type given, each one-pose kernel has its one signature compiled.
    for kernel in (kernels.add_one, kernels.mssd_one, kernels.mspd_one):
        assert len(kernel.signatures) == 1


def test_bad_points_camera_and_symmetries_raise_input_error():
    R, t = np.eye(3), T_GT
    syms = symmetry_transformations(ASYM)
    with pytest.raises(InputError, match="model points"):
        pe.mssd(R, t, R, t, np.zeros((0, 3)), syms)
    with pytest.raises(InputError, match="model points must have shape Nx3"):
        pe.add(R, t, R, t, np.zeros((5, 2)))
    with pytest.raises(InputError, match="camera matrix"):
        pe.mspd(R, t, R, t, PTS_ASYM, syms, np.zeros((3, 3)))
    with pytest.raises(InputError, match="symmetr"):
        pe.mssd(R, t, R, t, PTS_ASYM, (np.zeros((0, 3, 3)), np.zeros((0, 3))))
    # BOP layouts are accepted: R as 9 row-major values, t as a 3x1 column.
    assert pe.translation_error_mm(np.array([[1.0], [2.0], [3.0]]), [1.0, 2.0, 3.0]) == 0.0
    assert pe.rotation_error_deg(np.eye(3).ravel(), np.eye(3)) == 0.0


@pytest.mark.parametrize("bad, match", [
    ([[1066.8, 0.0, 312.99], [0.0, np.nan, 241.31], [0.0, 0.0, 1.0]], "K contains NaN"),
    ([[1066.8, 0.0, 312.99], [0.0, -1067.5, 241.31], [0.0, 0.0, 1.0]], "positive focal"),
    ([[1066.8, 0.0, 312.99], [0.0, 1067.5, 241.31], [0.0, 2e-8, 1.0]], "last row 0 0 1"),
])
def test_a_bad_camera_matrix_is_named_on_every_path(bad, match):
    # A float array goes to the compiled kernel as it is, which tests K itself; a list is
    # checked first. Both raise the same error, K's before a bad pose's.
    syms = symmetry_transformations(DISC)
    R, t = np.eye(3), T_GT.copy()
    for K_bad in (np.array(bad), bad):
        for t_e in (t + 1.0, np.array([np.nan, 0.0, 1.0])):
            with pytest.raises(InputError, match=match):
                pe.mspd(R, t_e, R, t, PTS_ASYM, syms, K_bad)
    pr = pe.model_points(PTS_ASYM).projection
    bad_camera = kernels.mspd_one(pr.xT, R, t, R, t, *syms, *pr.arrays, np.array(bad))
    assert bad_camera == kernels.BAD_CAMERA
    assert kernels.mspd_one(pr.xT, R, t * np.nan, R, t, *syms, *pr.arrays, K) == kernels.BAD_POSE


@pytest.mark.parametrize("k20, k22", [(1e-8, 1.0), (-1.1e-8, 1.0), (0.0, 1.0 - 1e-8),
                                      (0.0, 1.0 + 1.1e-8), (0.0, np.inf)])
def test_the_kernel_camera_test_is_the_python_one(k20, k22):
    K_ = K.copy()
    K_[2, 0], K_[2, 2] = k20, k22
    try:
        pe._camera(K_)
        accepted = True
    except InputError:
        accepted = False
    assert kernels.is_camera(K_) == accepted


_BIG = 3 * kernels.PROJECTED_BLOCK + 77  # three full blocks of MSPD's search and a partial one


@pytest.mark.parametrize("where", [0, kernels.PROJECTED_BLOCK - 1, kernels.PROJECTED_BLOCK,
                                   2 * kernels.PROJECTED_BLOCK + 5, _BIG - 1])
def test_the_worst_vertex_counts_in_any_block(where):
    # One far vertex decides MSSD and MSPD, in any block of MSPD's worst-vertex search.
    rng = np.random.default_rng(where)
    pts = rng.normal(size=(_BIG, 3)) * 20.0
    pts[where] = [90.0, -70.0, 50.0]
    syms = symmetry_transformations(DISC)
    R_e = Rotation.from_rotvec([0.05, -0.02, 0.03]).as_matrix() @ R_G
    _check_exact(R_e, T_GT + [2.0, -1.0, 3.0], R_G, T_GT, pts, syms)
    got = pe.surface_errors(R_e[None], (T_GT + [2.0, -1.0, 3.0])[None], R_G[None], T_GT[None],
                            pts, DISC, K, syms, keys=("mssd_mm", "mspd_px"))
    one = pe.pose_errors(R_e, T_GT + [2.0, -1.0, 3.0], R_G, T_GT, DISC, pts, K, syms)
    for key in got:
        assert got[key][0] == pytest.approx(one[key], rel=1e-12), key


@pytest.mark.parametrize("flipped", [False, True])
@pytest.mark.parametrize("pts", ["asym", "symmetric"])
def test_mspd_drops_symmetries_that_cannot_win_exactly(flipped, pts):
    # A symmetry is dropped once a vertex is farther off than the best symmetry's worst: near
    # the identity the flip goes after a block; near the flip the identity is measured fully.
    # On a point set mapped onto itself by the flip both maxima tie, to round-off.
    syms = symmetry_transformations(DISC)
    x = np.random.default_rng(5).normal(size=(_BIG, 3)) * 20.0 if pts == "asym" else PTS_DISC
    R_e = Rotation.from_rotvec([0.02, -0.01, 0.03]).as_matrix() @ R_G
    t_e = T_GT + [2.0, -1.0, 3.0]
    if flipped:
        R_e, t_e = R_e @ syms[0][1], R_e @ syms[1][1] + t_e
    for R, t in ((R_e, t_e), (R_G, T_GT + [0.5, 0.0, 0.0])):  # the latter: a pure shift
        want = mspd_loop(R, t, R_G, T_GT, x, syms, K)
        assert pe.mspd(R, t, R_G, T_GT, x, syms, K) == pytest.approx(want, rel=1e-12)
        got = pe.surface_errors(R[None], t[None], R_G[None], T_GT[None], x, DISC, K, syms,
                                keys=("mspd_px",))
        assert got["mspd_px"][0] == pytest.approx(want, rel=1e-12)


def test_a_vertex_at_depth_zero_leaves_mspd_undefined():
    # The vertex -t_gt is at depth 0 in both poses: its projected error is 0/0, a NaN (with
    # its sign bit set on x86) that counts as the largest error, as in the reference.
    syms = symmetry_transformations(ASYM)
    pts = np.r_[PTS_ASYM, [-T_GT]]
    t_e = T_GT + [1.0, 0.0, 0.0]
    with np.errstate(invalid="ignore", divide="ignore"):
        assert np.isnan(ref.mspd(np.eye(3), t_e, np.eye(3), T_GT, pts, syms, K))
    assert not np.isfinite(pe.mspd(np.eye(3), t_e, np.eye(3), T_GT, pts, syms, K))
    got = pe.surface_errors(np.eye(3)[None], t_e[None], np.eye(3)[None], T_GT[None], pts, ASYM,
                            K, syms, keys=("mspd_px",))
    assert not np.isfinite(got["mspd_px"][0])


# --------------------------------------------------------------------------- branch and bound
# MSSD/MSPD evaluate only the symmetries that can still win on all vertices, then measure
# those directly; the oracle is the plain per-symmetry loop (1e-9).

_B = np.random.default_rng(11)
_N = 1500  # > 4x the probe vertices, so pruning is on
_u, _v = _B.uniform(0, 2 * np.pi, (2, _N))
MESHES = {
    # Non-convex: a torus (most vertices inside the hull) with an off-centre bump.
    "torus": np.c_[(40 + 12 * np.cos(_v)) * np.cos(_u), (40 + 12 * np.cos(_v)) * np.sin(_u),
                   12 * np.sin(_v) + 8 * (np.cos(_u) > 0.9)],
    "blob": _B.normal(size=(_N, 3)) * [40.0, 25.0, 15.0] + [3.0, 1.0, -2.0],
    "flat": np.c_[_B.uniform(-40, 40, (_N, 2)), np.zeros(_N)],  # a plane: no 3-D hull
    "line": np.c_[np.linspace(-50, 50, _N), np.zeros((_N, 2))],  # all vertices on one axis
}
CYL_FLIP = info(209, disc=[flip_z_about_offset()], cont=[((0.2, 0.1, 1.0), OFFSET)])  # 630
SYM_MODELS = {"cont+disc": CYL_FLIP, "cont": CYL, "disc": DISC, "none": ASYM}


def _check_exact(R_e, t_e, R_g, t_g, pts, syms):
    """MSSD and MSPD == the plain per-symmetry loop to 1e-9."""
    x = pts.x if isinstance(pts, pe.ModelPoints) else pts
    assert pe.mssd(R_e, t_e, R_g, t_g, pts, syms) == pytest.approx(
        mssd_loop(R_e, t_e, R_g, t_g, x, syms), rel=1e-9, abs=1e-12)
    assert pe.mspd(R_e, t_e, R_g, t_g, pts, syms, K) == pytest.approx(
        mspd_loop(R_e, t_e, R_g, t_g, x, syms, K), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("mesh", sorted(MESHES))
@pytest.mark.parametrize("model", sorted(SYM_MODELS))
def test_pruned_metrics_equal_the_loop(mesh, model):
    rng = np.random.default_rng(len(mesh) * 31 + len(model))
    syms = symmetry_transformations(SYM_MODELS[model])
    R_g = Rotation.random(random_state=rng).as_matrix()
    # Near GT under a random symmetry (much pruning), a fair error, and far off (little).
    for spread in (0.005, 0.2, 3.0):
        k = int(rng.integers(len(syms[0])))
        R_e = Rotation.from_rotvec(rng.normal(size=3) * spread).as_matrix() @ R_g @ syms[0][k]
        t_e = R_g @ syms[1][k] + T_GT + rng.normal(size=3) * 30 * spread
        _check_exact(R_e, t_e, R_g, T_GT, MESHES[mesh], syms)


def _evaluated_symmetries(monkeypatch, n_pts: int) -> list[int]:
    """Record how many symmetries the branch and bound evaluates on all vertices."""
    seen: list[int] = []
    for name, n_maps in (("_max_sq_dist", 2), ("_max_sq_proj_dist", 1)):
        def counting(*args, _kernel=getattr(pe, name), _n=n_maps):
            if len(args[0]) == n_pts:  # called as (*rows, maps...)
                seen.append(len(args[-_n]))
            return _kernel(*args)
        monkeypatch.setattr(pe, name, counting)
    return seen


@pytest.mark.parametrize("spread, most", [(0.02, 4), (1.0, 64)])
def test_pruning_evaluates_few_symmetries_on_all_vertices(monkeypatch, spread, most):
    syms = symmetry_transformations(CYL_FLIP)
    rng = np.random.default_rng(2)
    R_g = Rotation.from_rotvec([0.3, -0.5, 0.2]).as_matrix()
    R_e = Rotation.from_rotvec(rng.normal(size=3) * spread).as_matrix() @ R_g
    t_e = T_GT + rng.normal(size=3) * 20 * spread
    # An ellipsoid's surface: every vertex is on the hull, so MSSD prunes on all of them too.
    d = MESHES["blob"] / np.linalg.norm(MESHES["blob"], axis=1, keepdims=True)
    shell = pe.ModelPoints(d * [40.0, 25.0, 15.0])
    assert len(shell.hull) == _N
    for metric in (lambda: pe.mssd(R_e, t_e, R_g, T_GT, shell, syms),
                   lambda: pe.mspd(R_e, t_e, R_g, T_GT, shell, syms, K)):
        seen = _evaluated_symmetries(monkeypatch, _N)
        metric()
        assert 1 <= sum(seen) <= most, seen  # of 630


def test_probe_vertices_are_hull_vertices_and_prepared_once():
    from scipy.spatial import ConvexHull
    pts = MESHES["torus"].copy()
    pts.setflags(write=False)
    prepared = pe.model_points(pts)
    assert pe.model_points(pts) is prepared  # a read-only array is checked once
    assert pe.model_points(prepared) is prepared
    probe = prepared.probe
    assert 20 < len(probe) <= 256
    hull = set(ConvexHull(pts).vertices.tolist())
    assert set(probe.tolist()) <= hull
    assert len(prepared.hull) == len(hull)
    assert len(pe.model_points(MESHES["flat"]).probe) > 0  # no hull needed for a flat model
    assert len(pe.model_points(MESHES["flat"]).hull) == _N  # no 3-D hull: every vertex


@settings(max_examples=20, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
       st.lists(st.floats(-150.0, 150.0), min_size=3, max_size=3), st.integers(0, 629),
       st.sampled_from(sorted(MESHES)))
def test_pruned_metrics_are_exact_for_any_pose(rv, sh, k, mesh):
    syms = symmetry_transformations(CYL_FLIP)
    R_e = Rotation.from_rotvec(rv).as_matrix() @ R_G @ syms[0][k]
    _check_exact(R_e, R_G @ syms[1][k] + T_GT + np.asarray(sh), R_G, T_GT, MESHES[mesh], syms)


@pytest.mark.parametrize("mesh", ["torus", "blob"])
def test_exact_with_a_poor_probe(monkeypatch, mesh):
    # A few arbitrary probe vertices: loose bounds whose order differs from the true one, so
    # many symmetries are evaluated and an unsound pruning rule would show.
    monkeypatch.setattr(pe, "_probe_vertices", lambda x: np.arange(0, len(x), 151))
    syms = symmetry_transformations(CYL_FLIP)
    rng = np.random.default_rng(17)
    for spread in (0.05, 0.5, 2.0):
        R_e = Rotation.from_rotvec(rng.normal(size=3) * spread).as_matrix() @ R_G
        _check_exact(R_e, T_GT + rng.normal(size=3) * 20 * spread, R_G, T_GT,
                     pe.ModelPoints(MESHES[mesh]), syms)


# --------------------------------------------------------------------------- poses as given
# Real GT rotations are not exactly orthonormal (LM-O: |R R^T - I| up to 9.6e-3, det 1.014);
# every metric is the definition on R and t exactly as given, like the BOP toolkit's.

def _skewed(R: np.ndarray, rng: np.random.Generator, dev: float) -> np.ndarray:
    """R times (I + E), |E| ~ dev: a rotation as a real annotation stores it."""
    return R @ (np.eye(3) + rng.uniform(-dev, dev, size=(3, 3)))


@pytest.mark.parametrize("mesh", ["torus", "blob", "flat", "cyl", "disc"])
def test_every_metric_is_the_definition_on_a_non_orthonormal_gt(mesh):
    pts = {"cyl": PTS_CYL, "disc": PTS_DISC}.get(mesh, MESHES.get(mesh))
    rng = np.random.default_rng(len(mesh))
    for model in (ASYM, DISC, CYL_FLIP):
        syms = symmetry_transformations(model)
        for spread in (0.01, 0.3):
            R_true = Rotation.random(random_state=rng).as_matrix()
            R_g = _skewed(R_true, rng, 1e-2)
            assert np.abs(R_g @ R_g.T - np.eye(3)).max() > 5e-3
            R_e = Rotation.from_rotvec(rng.normal(size=3) * spread).as_matrix() @ R_true
            t_e = T_GT + rng.normal(size=3) * 30 * spread
            args = (R_e, t_e, R_g, T_GT, pts)
            assert pe.add(*args) == pytest.approx(ref.add(*args), rel=1e-9)
            assert pe.adi(*args) == pytest.approx(ref.adi(*args), rel=1e-9)
            assert pe.mssd(*args, syms) == pytest.approx(ref.mssd(*args, syms), rel=1e-9)
            assert pe.mspd(*args, syms, K) == pytest.approx(ref.mspd(*args, syms, K), rel=1e-9)


@pytest.mark.parametrize("dev", [0.0, 1e-7, 1e-3])
@pytest.mark.parametrize("mesh", ["torus", "blob", "flat", "line", "cyl", "disc", "dup", "tiny"])
def test_adi_is_exact_on_ties_degenerate_models_and_a_skewed_estimate(mesh, dev):
    # Symmetric point sets (cyl, disc) give exact ties between nearest vertices; "dup" repeats
    # every vertex; flat, line and tiny have no 3-D Delaunay graph (KD-tree path); a skewed
    # estimate rotation makes the camera metric differ from the model frame's.
    rng = np.random.default_rng(int(dev * 1e7) + len(mesh))
    pts = {"cyl": PTS_CYL, "disc": PTS_DISC, "dup": np.repeat(MESHES["blob"][:400], 2, axis=0),
           "tiny": MESHES["blob"][:4]}.get(mesh, MESHES.get(mesh))
    for spread in (0.0, 0.02, 0.5, 3.0):
        R_g = _skewed(Rotation.random(random_state=rng).as_matrix(), rng, 5e-3)
        R_e = _skewed(Rotation.from_rotvec(rng.normal(size=3) * spread).as_matrix() @ R_g, rng, dev)
        t_e = T_GT + rng.normal(size=3) * 30 * spread
        assert pe.adi(R_e, t_e, R_g, T_GT, pts) == pytest.approx(
            ref.adi(R_e, t_e, R_g, T_GT, pts), rel=1e-9, abs=1e-12), spread


def test_adi_walk_stops_without_a_read_only_where_no_other_site_can_be_as_near():
    # A translation-only error moves vertex c by f of the way to its nearest other site s:
    # below f = 1/2 the walk may stop at c without reading a neighbour (the bound
    # 2|y - c| < |s - c| holds only there), at f > 1/2 s is the nearest and must be found.
    s = pe.ModelPoints(MESHES["blob"]).sites
    rng = np.random.default_rng(5)
    _, near = s.tree.query(s.sites, k=2)
    for c in rng.choice(len(s.sites), 6, replace=False):
        for f in (0.3, 0.49, 0.499999, 0.500001, 0.51, 0.7):
            shift = f * (s.sites[near[c, 1]] - s.sites[c])
            args = (np.eye(3), T_GT - shift, np.eye(3), T_GT, MESHES["blob"])
            assert pe.adi(*args) == pytest.approx(ref.adi(*args), rel=1e-12), (c, f)


def test_adi_settles_near_ties_in_the_camera_frame():
    # A vertex exactly between two others in the model frame: under a stretched estimate
    # rotation the camera-frame nearest is the one along the stretched axis' short side.
    x = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]] + [[9.0, 9.0, 9.0]] * 2
                 + RNG.uniform(20, 30, size=(20, 3)).tolist())
    R_e = np.diag([1.0, 1.0 + 1e-3, 1.0])
    for R_g, t_g in ((np.eye(3), T_GT), (np.diag([1.0, 1.0, 1.0 + 5e-3]), T_GT + 1.0)):
        assert pe.adi(R_e, T_GT, R_g, t_g, x) == pytest.approx(ref.adi(R_e, T_GT, R_g, t_g, x),
                                                                rel=1e-12)


# --------------------------------------------------------------------------- many poses

@pytest.mark.parametrize("model", sorted(SYM_MODELS))
def test_many_poses_at_once_equal_one_at_a_time(model):
    rng = np.random.default_rng(len(model))
    info_ = SYM_MODELS[model]
    syms = symmetry_transformations(info_)
    pts = pe.ModelPoints(MESHES["torus"])
    n = 7
    R_g = np.stack([_skewed(Rotation.random(random_state=rng).as_matrix(), rng, 5e-3)
                    for _ in range(n)])
    R_e = np.stack([Rotation.from_rotvec(rng.normal(size=3) * 0.3).as_matrix() @ r for r in R_g])
    t_g = T_GT + rng.normal(size=(n, 3)) * 50
    t_e = t_g + rng.normal(size=(n, 3)) * 10
    Ks = np.stack([K * [[1 + 0.01 * k], [1], [1]] for k in range(n)])
    Ks[:, 2] = [0.0, 0.0, 1.0]
    for cams in (K, Ks):
        got = pe.surface_errors(R_e, t_e, R_g, t_g, pts, info_, cams, syms)
        for k in range(n):
            Kk = cams if cams.ndim == 2 else cams[k]
            one = pe.pose_errors(R_e[k], t_e[k], R_g[k], t_g[k], info_, pts, Kk, syms)
            for key in ("add_s_mm", "mssd_mm", "mspd_px"):
                assert got[key][k] == pytest.approx(one[key], rel=1e-12, abs=1e-12), (key, k)
            assert got["mssd_mm"][k] == pytest.approx(
                ref.mssd(R_e[k], t_e[k], R_g[k], t_g[k], pts.x, syms), rel=1e-9)
            assert got["mspd_px"][k] == pytest.approx(
                ref.mspd(R_e[k], t_e[k], R_g[k], t_g[k], pts.x, syms, Kk), rel=1e-9)
    with pytest.raises(InputError, match="disagree in length"):
        pe.surface_errors(R_e, t_e[:3], R_g, t_g, pts, info_, K, syms)
    with pytest.raises(InputError, match="camera matrices"):
        pe.surface_errors(R_e, t_e, R_g, t_g, pts, info_, Ks[:2], syms)


def test_adi_walk_table_holds_each_sites_first_neighbours_and_the_next_length():
    # A walk step reads the tabled neighbours and the CSR list past them only while the next
    # length is below its bound: the table must list the CSR neighbours in their order, give
    # the next one's exact length, and pad with the NaN site (never closer than any); each
    # site carries its nearest other site's squared distance.
    from metrics_node import kernels
    s = pe.ModelPoints(MESHES["blob"]).sites
    indptr, indices = s.graph
    words, next_length2 = s.table
    U = len(s.sites)
    # One 64-byte row a site: seen as float64 the site and its nearest distance, as uint32
    # (columns TABLE on) its tabled neighbours; both views of the same memory.
    assert words.shape == (U + 1, 16) and words.dtype == np.uint32
    assert np.shares_memory(words, s.rows)
    first = words[:U, kernels.TABLE:]
    assert first.shape == (U, kernels.FIRST) and np.all(words[U, kernels.TABLE:] == U)
    assert next_length2.shape == (U,) and next_length2.dtype == np.float64
    assert s.rows.shape == (U + 1, 8) and np.all(np.isnan(s.rows[U, :4]))
    np.testing.assert_array_equal(s.rows[:U, :3], s.sites)
    # The fourth column: the squared distance to the nearest other site (what lets a walk
    # stop without reading a neighbour), which the KD-tree confirms.
    d, _ = s.tree.query(s.sites, k=2)
    np.testing.assert_allclose(s.rows[:U, 3], d[:, 1] ** 2, rtol=1e-12)
    count = np.diff(indptr)
    assert count.min() < kernels.FIRST < count.max()  # both padding and overflow occur
    for site in range(U):
        k = min(count[site], kernels.FIRST)
        np.testing.assert_array_equal(first[site, :k], indices[indptr[site]:indptr[site] + k])
        assert np.all(first[site, k:] == U)
        if count[site] > kernels.FIRST:
            assert next_length2[site] == s.length2[indptr[site] + kernels.FIRST]
        else:
            assert np.isinf(next_length2[site])


def _projection_errors(P_e, P_g, x):
    """|pi(P_e x~) - pi(P_g x~)|^2 per point, as worst_projected forms it."""
    h = np.c_[x, np.ones(len(x))]
    (ue, ve, we), (ug, vg, wg) = (h @ P_e.T).T, (h @ P_g.T).T
    den = we * wg
    return ((ue * wg - ug * we) ** 2 + (ve * wg - vg * we) ** 2) / (den * den)


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), depth=st.floats(60.0, 3000.0),
       size=st.floats(0.01, 60.0), rot=st.floats(0.0, 1.0), shift=st.floats(0.0, 50.0))
def test_the_projected_bound_holds_over_its_box(seed, depth, size, rot, shift):
    # Near and far, tiny and large boxes, small and large errors: no point of a box is ever
    # above its bound (inf where the box reaches the camera plane).
    rng = np.random.default_rng(seed)
    R_g = Rotation.random(random_state=rng).as_matrix()
    t_g = np.r_[rng.normal(size=2) * 0.3 * depth, depth]
    R_e = Rotation.from_rotvec(rng.normal(size=3) * rot).as_matrix() @ R_g
    t_e = t_g + rng.normal(size=3) * shift
    P_e, P_g = K @ np.c_[R_e, t_e], K @ np.c_[R_g, t_g]
    centre = rng.normal(size=3) * 40.0
    half = rng.uniform(0.0, size, 3)
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1).T
    x = centre + np.r_[corners, rng.uniform(-1.0, 1.0, (200, 3))] * half
    out = np.empty(1)
    kernels.projected_bounds(P_e, P_g, centre[:, None].copy(), half[:, None].copy(), out)
    e = _projection_errors(P_e, P_g, x)
    w_min = min(float((x @ R_e.T + t_e)[:, 2].min()), float((x @ R_g.T + t_g)[:, 2].min()))
    if np.isinf(out[0]):
        return  # measured instead of bounded: always safe
    assert w_min > 0.0
    assert e.max() <= out[0], (e.max(), out[0])


@pytest.mark.parametrize("n_probe", [0, 1, 7, "all"])
def test_worst_projected_finds_the_max_whatever_the_probes(n_probe):
    # The probes only give a floor for skipping blocks: with none, a few arbitrary ones or
    # all of them the search returns a vertex of the maximal error.
    rng = np.random.default_rng(3)
    x = np.r_[rng.normal(size=(700, 3)) * [40.0, 25.0, 15.0], rng.uniform(-60, 60, (300, 3))]
    m = pe.ModelPoints(x)
    pr = m.projection
    for spread in (1e-7, 1e-3, 0.05, 0.5):
        R_e = Rotation.from_rotvec(rng.normal(size=3) * spread).as_matrix() @ R_G
        t_e = T_GT + rng.normal(size=3) * 100 * spread
        P_e, P_g = K @ np.c_[R_e, t_e], K @ np.c_[R_G, T_GT]
        probe = (pr.probe if n_probe == "all"
                 else np.sort(rng.choice(len(x), n_probe, replace=False)).astype(np.int64))
        i, _ = kernels.worst_projected(pr.xT, P_e, P_g, kernels._MAGNITUDE, pr.centre, pr.half,
                                       probe)
        e = _projection_errors(P_e, P_g, pr.xT.T)
        assert e[i] == pytest.approx(e.max(), rel=1e-12), spread


def test_mspd_is_exact_at_close_range_and_at_tiny_errors():
    # Strong perspective (a 120 mm object 150 mm from the camera) and errors of 1e-8 px.
    rng = np.random.default_rng(11)
    x = rng.normal(size=(3000, 3)) * [40.0, 30.0, 20.0]
    syms = symmetry_transformations(ASYM)
    for depth, spread in ((150.0, 0.3), (150.0, 1e-9), (700.0, 1e-9), (2500.0, 0.02)):
        R_g = Rotation.random(random_state=rng).as_matrix()
        t_g = np.array([10.0, -5.0, depth])
        R_e = Rotation.from_rotvec(rng.normal(size=3) * spread).as_matrix() @ R_g
        t_e = t_g + rng.normal(size=3) * 10 * spread
        assert pe.mspd(R_e, t_e, R_g, t_g, x, syms, K) == pytest.approx(
            mspd_loop(R_e, t_e, R_g, t_g, x, syms, K), rel=1e-9, abs=1e-12), (depth, spread)


def test_the_projected_bounds_are_tight_enough_to_skip_most_blocks():
    # The bound is what makes the search fast: near a block it is within a few percent of
    # the block's true max, and at a fair error most blocks lie below the probes' floor.
    rng = np.random.default_rng(5)
    x = rng.normal(size=(6000, 3)) * [40.0, 25.0, 15.0]
    pr = pe.ModelPoints(x).projection
    R_e = Rotation.from_rotvec([0.01, -0.008, 0.012]).as_matrix() @ R_G
    P_e, P_g = K @ np.c_[R_e, T_GT + [1.5, -1.0, 2.0]], K @ np.c_[R_G, T_GT]
    bounds = np.empty(pr.centre.shape[1])
    kernels.projected_bounds(P_e, P_g, pr.centre, pr.half, bounds)
    e = _projection_errors(P_e, P_g, pr.xT.T)
    per_block = np.maximum.reduceat(e, np.arange(0, len(e), kernels.PROJECTED_BLOCK))
    assert np.all(per_block <= bounds)
    assert np.median(bounds / per_block) < 1.5
    assert np.mean(bounds < e[pr.probe].max()) > 0.5


def test_adi_names_a_singular_or_bad_estimate():
    # The compiled frame refuses a singular R_est or a NaN; the checks then say which input.
    R, t = np.eye(3), T_GT
    with pytest.raises(InputError, match="R_est is singular"):
        pe.adi(np.diag([1.0, 1.0, 0.0]), t, R, t, PTS_ASYM)
    with pytest.raises(InputError, match="t_est contains NaN"):
        pe.adi(R, t * np.nan, R, t, PTS_ASYM)
    with pytest.raises(InputError, match="R_gt must have shape 3x3"):
        pe.adi(R, t, np.eye(4), t, PTS_ASYM)
    # A skewed estimate (singular values 0.98-1.02) is measured as given, in the camera frame.
    R_e = np.diag([1.02, 1.0, 0.98]) @ Rotation.from_rotvec([0.02, 0.01, -0.03]).as_matrix()
    assert pe.adi(R_e, t + 1.0, R, t, PTS_ASYM) == pytest.approx(
        ref.adi(R_e, t + 1.0, R, t, PTS_ASYM), rel=1e-12)
