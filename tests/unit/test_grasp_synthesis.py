"""Grasp synthesis: the pure geometry (grasp_geometry.py) and the planner's pure steps (no
simulation here)."""
from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from mujoco_grasp_sim import grasp_geometry as geo
from mujoco_grasp_sim import grasp_synthesis as gs
from mujoco_grasp_sim.margins import estimate_for_hand_error
from mujoco_grasp_sim.plan import grasp_from_entry, hand_frame, planned_hand_pose, ReferenceGrasp


def franka_like_boxes() -> geo.HandBoxes:
    """Housing and two open fingers (block + pad) as the Franka Hand's YAML lays them out."""
    c = np.array([[0, 0, 0.030], [0, 0.052, 0.0854], [0, 0.042, 0.1034],
                  [0, -0.052, 0.0854], [0, -0.042, 0.1034]], float)
    h = np.array([[0.03, 0.1, 0.028], [0.0105, 0.008, 0.027], [0.0085, 0.002, 0.0095],
                  [0.0105, 0.008, 0.027], [0.0085, 0.002, 0.0095]], float)
    return geo.HandBoxes(c, np.repeat(np.eye(3)[None], 5, 0), h,
                         np.array([False, False, True, False, True]), 0.1034)


def solid_of(*meshes: trimesh.Trimesh, C: np.ndarray | None = None) -> geo.Solid:
    return geo.Solid.from_hulls([(np.asarray(m.vertices) / 1000.0, np.asarray(m.faces)) for m in meshes],
                                np.eye(4) if C is None else C)


def square_ring(r_in: float = 36.0, r_out: float = 54.0, half: float = 9.0, n: int = 16) -> list[trimesh.Trimesh]:
    """A ring (mm) of square section as n convex sectors, the way CoACD cuts a torus."""
    parts = []
    for k in range(n):
        a = np.linspace(2 * np.pi * k / n, 2 * np.pi * (k + 1) / n, 3)
        pts = [[r * np.cos(t), r * np.sin(t), z] for t in a for r in (r_in, r_out) for z in (-half, half)]
        parts.append(trimesh.convex.convex_hull(np.array(pts)))
    return parts


# --- the solid and its antipodal pairs ------------------------------------------------------

def test_antipodal_pairs_of_a_box_are_its_widths_that_fit() -> None:
    solid = solid_of(trimesh.creation.box([50, 60, 100]))
    pts, nrm = solid.surface(3000)
    pairs = geo.antipodal_pairs(solid, pts, nrm, 0.003, 0.07, 30.0)
    assert len(pairs) > 1000
    widths = np.unique(np.round(pairs.width, 4))
    assert set(widths) == {0.05, 0.06}  # the 100 mm height does not fit the stroke
    np.testing.assert_allclose(pairs.cos_q, 1.0, atol=1e-9)  # opposite faces
    np.testing.assert_allclose(pairs.q, pairs.p + pairs.width[:, None] * pairs.axis, atol=1e-12)
    assert np.all(np.abs(solid.depth(pairs.q)) < 1e-6)  # q on the surface too


def test_the_friction_cone_decides_on_a_frustum() -> None:
    """A frustum whose side slopes 20 deg: the normals of opposite sides are 40 deg apart."""
    height = 15.0 / np.tan(np.radians(20.0))  # radius 40 mm at the base, 25 mm at the top
    a = 2 * np.pi * np.arange(48) / 48
    rim = [[r * np.cos(t), r * np.sin(t), z] for t in a for r, z in ((40.0, 0.0), (25.0, height))]
    solid = solid_of(trimesh.convex.convex_hull(np.array(rim)))
    pts, nrm = solid.surface(4000)
    side = np.abs(nrm[:, 2]) < 0.9  # the slanted side, not the caps
    loose = geo.antipodal_pairs(solid, pts[side], nrm[side], 0.003, 0.2, 45.0)
    tight = geo.antipodal_pairs(solid, pts[side], nrm[side], 0.003, 0.2, 35.0)
    slope = 20.0
    # (the lower part's closing lines leave through the base instead: not antipodal)
    assert len(loose) > 0.2 * np.count_nonzero(side)
    assert np.all(loose.cos_q >= np.cos(np.radians(45.0)) - 1e-12)
    np.testing.assert_allclose(np.degrees(np.arccos(np.clip(loose.cos_q, -1, 1))), 2 * slope, atol=4.0)
    assert len(tight) == 0  # 2 x 20 deg is outside a 35 deg cone


def test_a_ring_is_pinched_across_its_tube_never_across_the_hole() -> None:
    solid = solid_of(*square_ring())
    pts, nrm = solid.surface(4000)
    radial = np.hypot(pts[:, 0], pts[:, 1])
    # the faces where the sectors touch are not surface: every kept normal is radial or vertical
    tangential = np.abs(nrm[:, 0] * -pts[:, 1] + nrm[:, 1] * pts[:, 0]) / np.maximum(radial, 1e-9)
    assert np.mean(tangential > 0.3) < 0.02  # (but for a few within a lift of an edge)
    pairs = geo.antipodal_pairs(solid, pts, nrm, 0.003, 0.07, 20.0)
    assert len(pairs) > 0.8 * len(pts)
    np.testing.assert_allclose(pairs.width, 0.018, atol=1e-3)  # the tube, 18 mm either way (chords)
    r_centre = np.hypot(pairs.centre[:, 0], pairs.centre[:, 1])
    assert np.all((r_centre > 0.035) & (r_centre < 0.0545))  # inside the tube (its chords)


def test_a_cylinder_gives_its_diameter_and_not_its_length() -> None:
    solid = solid_of(trimesh.creation.cylinder(radius=20.0, height=100.0, sections=40))
    pts, nrm = solid.surface(3000)
    pairs = geo.antipodal_pairs(solid, pts, nrm, 0.003, 0.07, 10.0)
    assert len(pairs) > 0.5 * len(pts)
    assert pairs.width.max() <= 0.040 + 1e-6 and np.median(pairs.width) > 0.039


def test_a_big_hull_is_planned_on_a_subsample_that_stays_close() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=30.0)  # 20 480 faces
    solid = solid_of(sphere)
    assert len(solid.A[0]) <= 256
    pts, _ = trimesh.sample.sample_surface(sphere, 500, seed=1)
    depth = solid.depth(pts / 1000.0)[0]
    assert np.all(depth >= -1e-9) and np.all(depth < 0.003)  # inscribed, within 3 mm


def test_spread_pairs_keeps_the_centroid_pair_first_and_spaces_the_rest() -> None:
    solid = solid_of(trimesh.creation.box([40, 40, 40]))
    pts, nrm = solid.surface(3000)
    pairs = geo.antipodal_pairs(solid, pts, nrm, 0.003, 0.07, 30.0)
    kept = geo.spread_pairs(pairs, 20, np.zeros(3), 0.008, 20.0)
    assert len(kept) == 20
    first = np.linalg.norm(pairs.centre, axis=1).min()
    assert np.linalg.norm(kept.centre[0]) == pytest.approx(first)
    for i in range(len(kept)):
        for j in range(i):
            same_axis = abs(kept.axis[i] @ kept.axis[j]) > np.cos(np.radians(20.0))
            assert not same_axis or np.linalg.norm(kept.centre[i] - kept.centre[j]) >= 0.008


# --- hand frames, sweeps, the table ---------------------------------------------------------

def test_frames_turn_the_approach_all_the_way_round_the_closing_axis() -> None:
    axes = np.array([[1.0, 0, 0], [0, 0, 1.0], [0.6, 0.0, 0.8]])
    R, owner = geo.frames_about(axes, 12, max_up=0.26)
    for Rk, k in zip(R, owner):
        np.testing.assert_allclose(Rk.T @ Rk, np.eye(3), atol=1e-12)
        assert np.linalg.det(Rk) == pytest.approx(1.0)
        np.testing.assert_allclose(Rk[:, 1], axes[k] / np.linalg.norm(axes[k]), atol=1e-12)
        assert Rk[2, 2] <= 0.26 + 1e-12
    horizontal = R[owner == 0]
    assert horizontal[0][:, 2] @ [0, 0, -1] == pytest.approx(1.0)  # starts straight down
    assert len(horizontal) == 7  # of 12: down, the five tilted, level both ways (not upwards)
    assert np.count_nonzero(owner == 1) == 12  # a vertical axis: every side approach


def test_swept_hits_is_the_approach_path_of_the_boxes() -> None:
    boxes = geo.HandBoxes(np.zeros((1, 3)), np.eye(3)[None], np.array([[0.01, 0.01, 0.01]]), None, 0.0)
    T = np.eye(4)[None]
    pts = {"ahead on the path": [0, 0, -0.05], "at the grasp": [0, 0, 0.005],
           "beside": [0.02, 0, -0.05], "beyond the grasp": [0, 0, 0.02],
           "behind the start": [0, 0, -0.2]}
    hit = {k: bool(geo.swept_hits(np.array([p]), T, boxes, 0.10)[0]) for k, p in pts.items()}
    assert hit == {"ahead on the path": True, "at the grasp": True, "beside": False,
                   "beyond the grasp": False, "behind the start": False}
    # a box turned 45 deg about x sweeps a slanted prism: its corner reaches farther in y
    R = Rotation.from_rotvec([np.pi / 4, 0, 0]).as_matrix()
    turned = geo.HandBoxes(np.zeros((1, 3)), R[None], np.array([[0.01, 0.01, 0.01]]), None, 0.0)
    assert geo.swept_hits(np.array([[0, 0.0135, -0.05]]), T, turned, 0.10)[0]
    assert not geo.swept_hits(np.array([[0, 0.0135, -0.05]]), T, boxes, 0.10)[0]


def test_table_gap_back_off_and_table_height() -> None:
    boxes = franka_like_boxes()
    T = np.eye(4)
    T[:3, :3] = hand_frame([0, 0, -1], [0, 1, 0])
    T[2, 3] = 0.115
    lowest = 0.115 - 0.1129  # the pads' lower edge: 0.1034 + 0.0095 below the flange
    assert geo.table_gap(T[None], boxes, 0.16)[0] == pytest.approx(lowest)
    backed = geo.back_off_table(T[None], boxes, 0.16, 0.004, 0.01)
    assert geo.table_gap(backed, boxes, 0.16)[0] == pytest.approx(0.004)
    assert np.array_equal(geo.back_off_table(T[None], boxes, 0.16, 0.004, 0.001), T[None])  # too far
    placed = geo.at_table_height(np.stack([T, T]), boxes, 0.0025, 0.05)
    assert len(placed) == 2 and geo.table_gap(placed, boxes, 0.16)[0] == pytest.approx(0.0025)
    side = T.copy()
    side[:3, :3] = hand_frame([1, 0, 0], [0, 1, 0])
    assert len(geo.at_table_height(side[None], boxes, 0.0025, 0.05)) == 0  # only downward hands


def test_the_geometric_probe_moves_the_hand_as_a_pose_error_does() -> None:
    """perturbed() is what margins.estimate_for_hand_error makes the trial do (eq. 4)."""
    C = np.eye(4)
    C[:3, :3] = Rotation.from_rotvec([0.3, -0.2, 1.0]).as_matrix()
    C[:3, 3] = [0.01, -0.02, 0.03]
    T_hand = np.eye(4)
    T_hand[:3, :3] = hand_frame([0.2, 0.1, -0.9], [1, -0.3, 0.1])
    T_hand[:3, 3] = [0.02, 0.01, 0.25]
    ref = ReferenceGrasp(1, "parallel", np.linalg.inv(C) @ T_hand, 0.06, None, 0.1)
    runner = SimpleNamespace(scene=lambda _o: (SimpleNamespace(obj=SimpleNamespace(canonical_pose=C),
                                                               gripper=SimpleNamespace(tcp_offset=0.1034)),
                                               None))
    for _, off, rot in gs.PROBE:
        T_gt, T_est = estimate_for_hand_error(runner, ref, off, rot)
        planned = planned_hand_pose(T_gt, T_est, C, ref.hand_in_sim(C))
        ours = geo.perturbed(T_hand[None], 0.1034, np.array(off), np.array(rot))[0]
        np.testing.assert_allclose(ours, planned, atol=1e-12)


def test_the_probe_mixes_offsets_and_turns_on_every_axis() -> None:
    assert len(gs.PROBE) >= 24
    offsets = np.array([o for _, o, r in gs.PROBE if np.any(o)])
    turns = np.array([r for _, o, r in gs.PROBE if np.any(r)])
    for axis in range(3):
        along = np.abs(offsets[:, axis])
        assert {round(1000 * v) for v in along[along > 0]} == {5, 10}
        about = np.abs(turns[:, axis])
        deg = np.degrees(about[about > 0])
        assert deg.min() >= 5 - 1e-9 and deg.max() <= 15 + 1e-9
    assert len({n for n, _, _ in gs.PROBE}) == len(gs.PROBE)


# --- what the hands close on ----------------------------------------------------------------

def test_pad_contacts_find_the_antipodal_pair_of_a_box() -> None:
    box = trimesh.creation.box([50, 60, 100])
    box.apply_translation([0, 0, 50])
    solid = solid_of(box)
    pts, nrm = solid.surface(3000)
    R = hand_frame([0, 0, -1], [0, 1, 0])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [0, 0, 0.09 + 0.1034]  # grasp centre 1 cm under the top
    pc = geo.pad_contacts((pts - T[:3, 3]) @ R, nrm @ R, franka_like_boxes(), 35.0)
    assert pc is not None
    assert pc["width"] == pytest.approx(0.06, abs=1e-3) and abs(pc["center_y"]) < 1e-3
    assert pc["antipodal"] == pytest.approx(1.0, abs=1e-6) and pc["in_cone"] == 1.0
    T[:3, 3] = [0, 0, 0.25 + 0.1034]  # pads above the box: nothing between them
    assert geo.pad_contacts((pts - T[:3, 3]) @ R, nrm @ R, franka_like_boxes(), 35.0) is None


def tendon_like_boxes() -> geo.HandBoxes:
    """Palm and six spread links, laid out as underactuated_hand.yaml (open)."""
    c = [[0, 0, 0.02]]
    rots = [np.eye(3)]
    halves = [[0.05, 0.062, 0.02]]
    for x, side in ((0.0, -1), (0.03, 1), (-0.03, 1)):
        R = Rotation.from_rotvec([side * np.radians(20.0), 0, 0]).as_matrix()
        for base, half in ((np.array([x, side * 0.05, 0.04]), 0.025),
                           (np.array([x, side * 0.05, 0.04]) + R @ [0, 0, 0.05], 0.02)):
            c.append(base + R @ [0, 0, half])
            rots.append(R)
            halves.append([0.01, 0.008, half])
    return geo.HandBoxes(np.array(c, float), np.array(rots), np.array(halves, float), None, 0.085)


def test_enclosed_counts_what_the_fingers_can_wrap_and_how_far_they_reach_past_it() -> None:
    boxes = tendon_like_boxes()
    tips = boxes.reach_z
    assert tips == pytest.approx(0.04 + 0.09 * np.cos(np.radians(20.0)) + 0.008 * np.sin(np.radians(20.0)), abs=1e-3)
    box = trimesh.creation.box([40, 50, 40])
    pts = trimesh.sample.sample_surface(box, 2000, seed=0)[0] / 1000.0
    deep = pts + [0, 0, tips - 0.025]  # its middle 25 mm short of the fingertips
    n, wrap = geo.enclosed(deep, boxes, 0.005)
    assert n > 500 and wrap == pytest.approx(0.025, abs=0.004)
    n, _ = geo.enclosed(pts + [0, 0, tips + 0.1], boxes, 0.005)  # beyond the fingertips
    assert n == 0


# --- the planner's choices ------------------------------------------------------------------

def test_ranking_success_first_then_robustness_then_geometry() -> None:
    results = [{"success": False, "score": 9.0}, {"success": True, "score": 1.0, "robustness": 0.5},
               {"success": True, "score": 0.5, "robustness": 0.875},
               {"success": True, "score": 2.0, "robustness": 0.5}]
    assert [r["score"] for r in gs.rank(results)] == [0.5, 2.0, 1.0, 9.0]


def test_the_search_spends_more_only_while_its_best_grasp_is_fragile() -> None:
    s = gs.DEFAULT_SETTINGS
    good = s.probe_good
    # nothing has succeeded yet: the none-yet budget of zero-error trials
    assert gs.simulation_budget(s, 0, -1) == (s.max_simulated_none_yet, s.probe_candidates_weak)
    # the best survives 75% of the probe: the small budget ends the search early
    assert gs.simulation_budget(s, 1, good) == (s.max_simulated, s.probe_candidates)
    # a fragile best: more candidates simulated and probed
    trials, probes = gs.simulation_budget(s, 2, good - 1)
    assert trials > s.max_simulated and probes > s.probe_candidates
    # --quick stays quick whatever it finds
    q = gs.QUICK_SETTINGS
    assert gs.simulation_budget(q, 1, 0) == (4, 1) == gs.simulation_budget(q, 1, len(gs.PROBE))


def test_diverse_skips_near_duplicates() -> None:
    R = hand_frame([0, 0, -1], [1, 0, 0])
    a = gs.Candidate("top", np.eye(4), score=2.0)
    a.T_hand[:3, :3] = R
    b = gs.Candidate("top", a.T_hand.copy(), score=1.9)
    b.T_hand[0, 3] += 0.005
    c = gs.Candidate("top", a.T_hand.copy(), score=1.0)
    c.T_hand[:3, :3] = hand_frame([0, 0, -1], [0, 1, 0])
    assert gs.diverse([a, b, c], 3) == [a, c]


def test_interleave_families_alternates_the_kinds_of_approach() -> None:
    cands = [gs.Candidate(f, np.eye(4), score=sc) for f, sc in
             (("side", 3.0), ("side", 2.9), ("side", 2.8), ("top", 1.0), ("top", 0.5))]
    assert [(c.family, c.score) for c in gs.interleave_families(cands)] == [
        ("side", 3.0), ("top", 1.0), ("side", 2.9), ("top", 0.5), ("side", 2.8)]


def test_the_weak_budget_only_appends_candidates_to_the_search_order() -> None:
    # 30 candidates 5 cm apart, alternating kinds in blocks: the first 20 simulated are the
    # order a search without the weak budget would use, whatever that budget is
    cands = []
    for k in range(30):
        T = np.eye(4)
        T[:3, :3] = hand_frame([0, 0, -1], [1, 0, 0])
        T[0, 3] = 0.05 * k
        cands.append(gs.Candidate("top" if k % 7 < 4 else "side", T, score=30.0 - k))
    s = gs.DEFAULT_SETTINGS
    n_first = max(s.max_simulated, s.max_simulated_none_yet)
    without = replace(s, max_simulated_weak=0)
    order, order_without = gs.simulation_order(cands, s), gs.simulation_order(cands, without)
    assert len(order_without) == n_first and len(order) == s.max_simulated_weak > n_first
    assert order[:n_first] == order_without
    assert {id(c) for c in order[n_first:]} == {id(c) for c in cands[n_first:s.max_simulated_weak]}


def test_candidates_of_a_box_clear_the_object_and_the_table_and_fit_the_stroke() -> None:
    boxes = franka_like_boxes()
    box = trimesh.creation.box([50, 60, 100])
    box.apply_translation([0, 0, 50])
    solid = solid_of(box)
    geom = gs.candidate_geometry("parallel", solid, np.array([0, 0, 0.05]), boxes, gs.DEFAULT_SETTINGS, 0.16)
    assert geom.candidates and geom.n_pairs > 0
    assert [c.score for c in geom.candidates] == sorted((c.score for c in geom.candidates), reverse=True)
    pts = np.vstack([solid.surface(3000)[0], solid.all_vertices])
    for c in geom.candidates:
        assert c.width_m <= 0.08 - 2 * gs.DEFAULT_SETTINGS.stroke_clearance_m + 1e-9
        assert not geo.swept_hits(pts, c.T_hand[None], boxes, 0.16)[0]
        assert geo.table_gap(c.T_hand[None], boxes, 0.16)[0] >= gs.DEFAULT_SETTINGS.table_clearance_m - 1e-9
        assert 0.0 <= c.geometric_probe <= 1.0
    best = geom.candidates[0]
    assert best.antipodal == pytest.approx(1.0, abs=1e-6) and best.geometric_probe > 0.9
    # wider than the stroke on every side: no pair, and the reason says so
    wide = trimesh.creation.box([120, 100, 90])
    wide.apply_translation([0, 0, 45])
    none = gs.candidate_geometry("parallel", solid_of(wide), np.array([0, 0, 0.045]), boxes,
                                 gs.DEFAULT_SETTINGS, 0.16)
    assert none.n_pairs == 0 and none.candidates == []
    assert gs._why_not("parallel", none, []).startswith("no antipodal pair fits the stroke (75 mm")


def test_the_reasons_for_no_grasp_name_what_was_measured() -> None:
    g = gs.Geometry([], n_pairs=40, n_poses=300, n_table=250, n_object=50, n_contact=0,
                    max_width_m=0.075, seconds=0.1)
    assert gs._why_not("parallel", g, []) == ("every candidate collides: the open hand meets the "
                                              "table in 250 and the object in 50 of 300 hand poses "
                                              "about 40 contact pairs")
    g.candidates = [gs.Candidate("top", np.eye(4))]
    tried = [{"fail_stage": "nothing_grasped"}, {"fail_stage": "approach_collision"},
             {"fail_stage": "nothing_grasped"}]
    assert gs._why_not("underactuated", g, tried) == (
        "every simulated candidate fails at zero error (3 simulated of 1 collision-free: "
        "1 approach_collision, 2 nothing_grasped)")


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
                gs.cache_key(box, "parallel", {"a": 1}, gs.SynthesisSettings(max_simulated=3)),
                # plan-grasps --quick is cached apart: a full search never gets a quick result
                gs.cache_key(box, "parallel", {"a": 1}, gs.QUICK_SETTINGS)}) == 6
