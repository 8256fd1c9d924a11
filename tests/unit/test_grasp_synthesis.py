"""Grasp synthesis: the pure sampling / filter / ranking core (no simulation here)."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from mujoco_grasp_sim import grasp_synthesis as gs
from mujoco_grasp_sim.plan import grasp_from_entry, hand_frame


def franka_like_boxes() -> gs.HandBoxes:
    """Housing and two open fingers (block + pad) as the Franka Hand's YAML lays them out."""
    c = np.array([[0, 0, 0.030], [0, 0.052, 0.0854], [0, 0.042, 0.1034],
                  [0, -0.052, 0.0854], [0, -0.042, 0.1034]], float)
    h = np.array([[0.03, 0.1, 0.028], [0.0105, 0.008, 0.027], [0.0085, 0.002, 0.0095],
                  [0.0105, 0.008, 0.027], [0.0085, 0.002, 0.0095]], float)
    return gs.HandBoxes(c, np.repeat(np.eye(3)[None], 5, 0), h,
                        np.array([False, False, True, False, True]), 0.1034)


def box_surface(size: tuple[float, float, float], z0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Points and normals on a box (m) resting on the table (z = 0)."""
    mesh = trimesh.creation.box(size)
    mesh.apply_translation([0, 0, size[2] / 2 + z0])
    return gs.hull_surface([(np.asarray(mesh.vertices), np.asarray(mesh.faces))], np.eye(4), 3000)


def test_advance_until_contact_is_the_first_box_a_point_meets() -> None:
    boxes = gs.HandBoxes(np.array([[0.0, 0.0, 0.0]]), np.eye(3)[None], np.array([[0.01, 0.01, 0.01]]),
                         None, 0.0)
    pts = np.array([[0, 0, 0.05], [0.02, 0, 0.05], [0, 0, -0.05], [0.005, 0.0, 0.0]])
    t = gs.advance_until_contact(pts, boxes)
    assert t[0] == pytest.approx(0.04)  # straight ahead: its front face (z = +0.01) reaches it
    assert t[1] == np.inf and t[2] == np.inf  # beside the path, behind the hand
    assert t[3] == 0.0  # already inside
    # a box turned 90 deg about x: its long side now lies along hand z
    R = hand_frame([0, 1, 0], [0, 0, 1])
    turned = gs.HandBoxes(np.zeros((1, 3)), R[None], np.array([[0.01, 0.01, 0.03]]), None, 0.0)
    face = np.max(np.abs(R @ np.diag([0.01, 0.01, 0.03])), axis=1)[2]  # its half extent along z
    assert gs.advance_until_contact(np.array([[0, 0, 0.05]]), turned)[0] == pytest.approx(0.05 - face)


def test_table_advance_stops_the_lowest_corner_at_the_clearance() -> None:
    boxes = franka_like_boxes()
    T = np.eye(4)
    T[:3, :3] = hand_frame([0, 0, -1], [0, 1, 0])
    T[2, 3] = 0.30
    lowest = 0.30 - 0.1129  # the pads' lower edge: centre 0.1034 + half 0.0095 below the flange
    assert gs.table_advance(T, boxes, 0.004) == pytest.approx(lowest - 0.004)
    T[:3, :3] = hand_frame([0, 0, 1], [0, 1, 0])  # approaching upwards never meets it
    assert gs.table_advance(T, boxes, 0.004) == np.inf


def test_pad_contacts_find_the_antipodal_pair_of_a_box() -> None:
    pts, nrm = box_surface((0.05, 0.06, 0.10))
    R = hand_frame([0, 0, -1], [0, 1, 0])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [0, 0, 0.09 + 0.1034]  # grasp centre 1 cm under the top
    pc = gs.pad_contacts((pts - T[:3, 3]) @ R, nrm @ R, franka_like_boxes(), 35.0)
    assert pc is not None
    assert pc["width"] == pytest.approx(0.06, abs=1e-3) and abs(pc["center_y"]) < 1e-3
    assert pc["antipodal"] == pytest.approx(1.0, abs=1e-6) and pc["in_cone"] == 1.0
    T[:3, 3] = [0, 0, 0.25 + 0.1034]  # pads above the box: nothing between them
    assert gs.pad_contacts((pts - T[:3, 3]) @ R, nrm @ R, franka_like_boxes(), 35.0) is None


def test_candidates_fit_the_stroke_and_clear_the_object_and_the_table() -> None:
    boxes = franka_like_boxes()
    pts, nrm = box_surface((0.05, 0.06, 0.10))
    com = np.array([0, 0, 0.05])
    cands = gs.sample_candidates("parallel", pts, nrm, com, boxes)
    assert cands and [c.score for c in cands] == sorted((c.score for c in cands), reverse=True)
    for c in cands:
        assert c.width_m <= 0.08 - 2 * 0.005 + 1e-9  # each open pad clears it by 5 mm
        pts_h = (pts - c.T_hand[:3, 3]) @ c.T_hand[:3, :3]
        assert np.all(gs.advance_until_contact(pts_h, boxes) > 0)  # nothing inside the hand
        corners = (c.T_hand[:3, :3] @ boxes.corners().T).T + c.T_hand[:3, 3]
        assert corners[:, 2].min() >= 0.004 - 1e-9
    best = cands[0]
    assert best.family == "top" and best.antipodal == pytest.approx(1.0)  # across two faces
    assert max(abs(best.closing @ [1, 0, 0]), abs(best.closing @ [0, 1, 0])) > 0.99
    # wider than the stroke on every side it can reach: no candidate at all
    wide, wide_n = box_surface((0.12, 0.10, 0.04))
    assert gs.sample_candidates("parallel", wide, wide_n, np.array([0, 0, 0.02]), boxes) == []


def test_approach_frames_are_rotations_from_above_and_the_side() -> None:
    frames = gs.approach_frames("parallel", gs.DEFAULT_SETTINGS)
    assert sum(f == "top" for f, _ in frames) == gs.DEFAULT_SETTINGS.top_closings_parallel
    for family, R in frames:
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        assert R[2, 2] <= 1e-12  # never from below the table
        if family == "top":
            np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-12)


def test_ranking_success_first_then_robustness_then_geometry() -> None:
    results = [{"success": False, "score": 9.0}, {"success": True, "score": 1.0, "robustness": 0.5},
               {"success": True, "score": 0.5, "robustness": 0.875},
               {"success": True, "score": 2.0, "robustness": 0.5}]
    assert [r["score"] for r in gs.rank(results)] == [0.5, 2.0, 1.0, 9.0]


def test_diverse_skips_near_duplicates() -> None:
    R = hand_frame([0, 0, -1], [1, 0, 0])
    a = gs.Candidate("top", np.eye(4), score=2.0)
    a.T_hand[:3, :3] = R
    b = gs.Candidate("top", a.T_hand.copy(), score=1.9)
    b.T_hand[0, 3] += 0.005
    c = gs.Candidate("top", a.T_hand.copy(), score=1.0)
    c.T_hand[:3, :3] = hand_frame([0, 0, -1], [0, 1, 0])
    assert gs.diverse([a, b, c], 3) == [a, c]


def test_the_entry_reads_back_as_the_same_hand_pose() -> None:
    C = np.eye(4)
    C[:3, :3] = hand_frame([0, 1, 0], [1, 0, 0]).T
    C[:3, 3] = [0.01, -0.02, 0.03]
    T = np.eye(4)
    T[:3, :3] = hand_frame([0.3, 0.1, -0.9], [1, -0.2, 0.3])
    T[:3, 3] = [0.02, 0.01, 0.2]
    entry = gs.to_grasp_entry(T, C, 0.1034, 0.06, 0.1, None)
    assert set(entry) == {"tcp_mm", "approach", "closing", "standoff_mm", "lift_mm"}
    ref = grasp_from_entry(entry, 7, "parallel", 0.1034)
    np.testing.assert_allclose(ref.hand_in_sim(C), T, atol=2e-4)  # rounding to 0.01 mm / 1e-4


def test_the_cache_key_follows_the_mesh_and_the_settings() -> None:
    box = trimesh.creation.box([50, 60, 100])
    k = gs.cache_key(box, "parallel", {"a": 1})
    assert k == gs.cache_key(box.copy(), "parallel", {"a": 1})
    moved = box.copy()
    moved.apply_translation([0, 0, 1])
    assert len({k, gs.cache_key(moved, "parallel", {"a": 1}), gs.cache_key(box, "underactuated", {"a": 1}),
                gs.cache_key(box, "parallel", {"a": 2}),
                gs.cache_key(box, "parallel", {"a": 1}, gs.SynthesisSettings(max_simulated=3))}) == 5


def test_interleave_families_alternates_top_and_side() -> None:
    cands = [gs.Candidate(f, np.eye(4), score=sc) for f, sc in
             (("side", 3.0), ("side", 2.9), ("side", 2.8), ("top", 1.0), ("top", 0.5))]
    assert [(c.family, c.score) for c in gs.interleave_families(cands)] == [
        ("side", 3.0), ("top", 1.0), ("side", 2.9), ("top", 0.5), ("side", 2.8)]
