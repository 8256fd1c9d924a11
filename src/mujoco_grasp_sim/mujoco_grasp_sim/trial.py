"""One grasp trial, the paper's way (Sec. III-B): an open-loop plan from an estimate.

The object rests at its canonical pose C; the estimate's deviation from the ground truth
is moved into the sim world (eqs. 1-3) and applied to the reference grasp (eq. 4). Then:
Stage 0 the hand waits clear of everything, back along the planned approach; Stage I it
moves to the pre-grasp pose and on to the grasp pose (min-jerk, open loop); Stage II the
single actuator closes for a fixed time; Stage III the hand lifts; then it holds still for
15 s. Success: after the hold, |dist(hand base, object centroid) - reference distance| is
within 5 cm and the object is well above the table (centroid above its rest height plus
half the lift).

Failure stages (the first one that explains the failure):
- ``approach_collision``: before Stage II the object was pushed (shifted or turned beyond
  the hand's thresholds, grippers/*.yaml ``approach_collision``) or the hand pressed on it
  or on the table harder than its ``push_force_n``; where that rule ``is_failure`` (the
  Franka Hand) the trial fails and stops at the end of Stage I; otherwise (the compliant
  underactuated hand) it runs on, and this is only the label of a trial that then fails;
- ``nothing_grasped``: no finger touches the object after Stage II, or the lift left it on
  the table;
- ``slipped_on_lift``: held at first but out of tolerance at the end of Stage III;
- ``dropped_during_hold``: fine after the lift, out of tolerance after the hold;
- ``infeasible_grasp``: the gripper cannot grasp this object at all (the reference grasp
  file says why, e.g. the egg box is wider than the Franka Hand's stroke on every side it
  can reach); nothing is simulated, whatever the estimate.
A trial that fails is stopped early once the object is back on the table (the hand cannot
pick it up again open-loop); ``sim_time_s`` says how far it ran.
"""
from __future__ import annotations

import time
from pathlib import Path
from collections import deque
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Callable

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from grasp_eval_core.errors import InputError
from grasp_eval_core.se3 import GT_ORTHO_TOL, make_T, rotation_angle, rotation_problem

from . import config as cfg
from .config import GRIPPERS
from .objects import (DEFAULT_PARAM_SET, ObjectModel, build_object_model, convex_parts_cached,
                      object_params)
from .plan import GraspPlan, ReferenceGrasp, make_plan
from .scene import Scene, build_scene

__all__ = ["GRIPPERS", "TrialOutcome", "TrialRunner", "TrialSettings", "FAIL_STAGES"]

FAIL_STAGES = ("approach_collision", "nothing_grasped", "slipped_on_lift", "dropped_during_hold",
               "infeasible_grasp")
MOTION_CHUNK_S = 0.01  # mocap target update interval while the hand moves
HOLD_CHUNK_S = 0.25  # check interval during the hold


@dataclass
class TrialOutcome:
    """Result of one trial. Poses are sim-world-from-body 4x4 matrices in metres."""

    success: bool
    fail_stage: str | None
    final_dev_m: float
    distance_ref_m: float
    distance_final_m: float
    T_plan: np.ndarray
    final_object_pose: np.ndarray
    sim_time_s: float
    wall_time_s: float
    stage_times: dict[str, float]
    approach_collision: bool = False
    finger_contact: bool = False
    object_height_m: float = 0.0  # centroid above its rest height at the end
    step_wall_s: float = 0.0  # part of wall_time_s spent inside mj_step
    motion: list[tuple[float, dict[str, np.ndarray]]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict (matrices as nested lists)."""
        out = asdict(self)
        out["T_plan"] = np.asarray(self.T_plan).tolist()
        out["final_object_pose"] = np.asarray(self.final_object_pose).tolist()
        out["motion"] = [{"t": t, "poses": {k: np.asarray(v).tolist() for k, v in poses.items()}}
                         for t, poses in self.motion]
        for key in ("final_dev_m", "distance_ref_m", "distance_final_m", "sim_time_s",
                    "wall_time_s", "object_height_m", "step_wall_s"):
            out[key] = float(out[key])
        out["stage_times"] = {k: float(v) for k, v in self.stage_times.items()}
        return out


def wxyz(R: np.ndarray) -> np.ndarray:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Min-jerk profile s(tau), tau in [0, 1]: zero velocity and acceleration at both ends."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2)


def segment(T0: np.ndarray, T1: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n poses (positions, wxyz quaternions) along a min-jerk path from T0 to T1, ending at T1."""
    s = min_jerk(np.arange(1, n + 1) / n)
    pos = T0[:3, 3] + s[:, None] * (T1[:3, 3] - T0[:3, 3])
    rots = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]])))(s)
    q = rots.as_quat()  # x y z w
    return pos, np.column_stack([q[:, 3], q[:, :3]])


class _Sim:
    """Stepping helpers around one MjData for one trial."""

    def __init__(self, scene: Scene, data: mujoco.MjData, record_hz: float) -> None:
        self.scene, self.model, self.data = scene, scene.model, data
        self.dt = scene.model.opt.timestep
        self.record_dt = 1.0 / record_hz if record_hz > 0 else 0.0
        self.next_frame = 0.0
        self.step_wall = 0.0  # wall time spent inside mj_step (for the overhead benchmark)
        self.motion: list[tuple[float, dict[str, np.ndarray]]] = []
        self.record_bodies = ["object", scene.gripper.base_body, *scene.gripper.finger_bodies]
        self.record_ids = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, b)
                           for b in self.record_bodies]
        # geom id -> is it a finger / hand / object / (object or table) geom: contact checks
        # run every few steps, and indexing these is ~10x cheaper than np.isin on the ids
        def mask(ids: Any) -> np.ndarray:
            m = np.zeros(self.model.ngeom, dtype=bool)
            m[np.asarray(ids, dtype=int)] = True
            return m

        self.is_finger, self.is_hand = mask(scene.finger_geoms), mask(scene.hand_geoms)
        self.is_object = mask(scene.object_geoms)
        self.is_object_or_table = mask(np.append(scene.object_geoms, scene.table_geom))
        if self.record_dt:
            self.record()

    def steps(self, seconds: float) -> int:
        return max(1, int(round(seconds / self.dt)))

    def set_target(self, pos: np.ndarray, quat: np.ndarray) -> None:
        self.data.mocap_pos[self.scene.mocap_id] = pos
        self.data.mocap_quat[self.scene.mocap_id] = quat

    def step(self, n: int) -> None:
        t0 = time.perf_counter()
        mujoco.mj_step(self.model, self.data, nstep=n)
        self.step_wall += time.perf_counter() - t0
        if self.record_dt and self.data.time + 1e-9 >= self.next_frame:
            self.record()

    def record(self) -> None:
        poses = {name: make_T(self.data.xmat[i].reshape(3, 3), self.data.xpos[i])
                 for name, i in zip(self.record_bodies, self.record_ids)}
        self.motion.append((float(self.data.time), poses))
        self.next_frame = self.data.time + self.record_dt

    def move(self, T0: np.ndarray, T1: np.ndarray, seconds: float,
             check: Callable[[], None] | None = None) -> None:
        """Drive the hand target along a min-jerk path in MOTION_CHUNK_S pieces."""
        chunk = self.steps(min(MOTION_CHUNK_S, self.record_dt or MOTION_CHUNK_S))
        n_chunks = max(1, int(round(self.steps(seconds) / chunk)))
        pos, quat = segment(T0, T1, n_chunks)
        for k in range(n_chunks):
            self.set_target(pos[k], quat[k])
            self.step(chunk)
            if check is not None:
                check()

    def wait(self, seconds: float, chunk_s: float, stop: Callable[[], bool] | None = None) -> bool:
        """Step with fixed targets; returns True if ``stop`` (asked every `chunk_s`) ended it
        early. Recording motion steps in smaller pieces but asks `stop` at the same instants,
        so a recorded trial has the same outcome as an unrecorded one."""
        chunk = self.steps(chunk_s)
        piece = self.steps(min(chunk_s, self.record_dt or chunk_s))
        total = self.steps(seconds)
        done = 0
        while done < total:
            n = min(chunk, total - done)
            for k in range(0, n, piece):
                self.step(min(piece, n - k))
            done += n
            if stop is not None and stop():
                return True
        return False

    # --- observations ---------------------------------------------------------------
    def object_pose(self) -> np.ndarray:
        i = self.scene.object_body
        return make_T(self.data.xmat[i].reshape(3, 3), self.data.xpos[i])

    def object_centroid(self) -> np.ndarray:
        return self.data.xipos[self.scene.object_body].copy()

    def hand_position(self) -> np.ndarray:
        return self.data.xpos[self.scene.hand_body].copy()

    def hand_object_distance(self) -> float:
        """|hand base - object centroid|: the paper's d, compared with the reference grasp's."""
        return float(np.linalg.norm(self.hand_position() - self.object_centroid()))

    def contact_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        n = self.data.ncon
        c = self.data.contact
        return c.geom1[:n], c.geom2[:n]

    def finger_touches_object(self) -> bool:
        g1, g2 = self.contact_pairs()
        f, o = self.is_finger, self.is_object
        return bool(np.any((f[g1] & o[g2]) | (f[g2] & o[g1])))

    def hand_push_force(self) -> float:
        """Total normal force (N) of the hand on the table and the object right now."""
        if self.data.ncon == 0:
            return 0.0
        g1, g2 = self.contact_pairs()
        h, other = self.is_hand, self.is_object_or_table
        idx = np.flatnonzero((other[g1] & h[g2]) | (other[g2] & h[g1]))
        force = np.zeros(6)
        total = 0.0
        for i in idx:
            mujoco.mj_contactForce(self.model, self.data, int(i), force)
            total += abs(force[0])
        return total


class _Settled:
    """Has the object come to rest in the still hand, for good?

    Over the last `window_s` of the hold (sampled every `chunk_s`, every sample counts, so a
    swing cannot alias) the centroid stayed within `motion_m` of where it was and the object
    turned less than `turn_rad`; and even drifting on at that rate `safety` times over for
    the rest of the hold, the deviation could not cross the success tolerance. Then the
    outcome of the full hold is already known. Never true with window 0.
    """

    def __init__(self, sim: _Sim, window_s: float, chunk_s: float, motion_m: float, turn_rad: float,
                 *, hold_end_s: float, deviation: Callable[[], float], tolerance_m: float,
                 safety: float = 4.0) -> None:
        self.sim, self.motion_m, self.turn_rad = sim, motion_m, turn_rad
        self.window_s, self.hold_end_s, self.safety = window_s, hold_end_s, safety
        self.deviation, self.tolerance_m = deviation, tolerance_m
        self.poses: deque[np.ndarray] = deque(maxlen=max(1, round(window_s / chunk_s)) + 1)
        self.enabled = window_s > 0

    def __call__(self) -> bool:
        if not self.enabled:
            return False
        self.poses.append(self.sim.object_pose())
        if len(self.poses) < self.poses.maxlen:
            return False
        first = self.poses[0]
        moved = max(float(np.linalg.norm(T[:3, 3] - first[:3, 3])) for T in self.poses)
        turned = max(rotation_angle(first[:3, :3].T @ T[:3, :3]) for T in self.poses)
        if moved >= self.motion_m or turned >= self.turn_rad:
            return False
        remaining_windows = max(0.0, self.hold_end_s - float(self.sim.data.time)) / self.window_s
        margin = abs(self.tolerance_m - self.deviation())
        return self.safety * moved * remaining_windows < margin


@dataclass(frozen=True)
class TrialSettings:
    """What a TrialRunner simulates with besides its dataset and gripper. Each field
    overrides the shipped parameters; the defaults are those parameters."""

    # Parameter set (objects/ and reference_grasps/ YAML): default from the dataset's name.
    param_set: str | None = None
    sim: Mapping[str, Any] | None = None  # over sim.yaml
    gripper: Mapping[str, Any] | None = None  # over the gripper's YAML
    # {obj_id: over objects/<set>.yaml}, ``coacd`` and ``canonical_rpy_deg`` included.
    objects: Mapping[int, Mapping[str, Any]] | None = None
    meshes: Mapping[int, Any] | None = None  # {obj_id: trimesh in mm}, instead of the dataset's
    cache_dir: Path | str | None = None  # default: config.cache_dir()


class TrialRunner:
    """Runs trials of given reference grasps for one gripper; compiled models are cached
    per object. Which grasp an object gets is grasp_source.GraspSource's business.

    ``dataset`` is a ``grasp_eval_core.bop.BopDataset`` (meshes in mm), or None when
    ``settings.meshes`` holds every object's mesh.
    """

    def __init__(self, dataset: Any | None, gripper: str,
                 settings: TrialSettings = TrialSettings()) -> None:
        self.gripper = cfg.check_gripper(gripper)
        self.dataset = dataset
        self.settings = settings
        self.params_name = param_set_name(settings.param_set or getattr(dataset, "name", None))
        self.sim = cfg.sim_config(settings.sim, "TrialSettings.sim")
        self.gripper_config = cfg.gripper_params(gripper, settings.gripper, "TrialSettings.gripper")
        self._scenes: dict[int, tuple[Scene, mujoco.MjData]] = {}

    # --- models ---------------------------------------------------------------------
    def with_object_override(self, obj_id: int, override: Mapping[str, Any]) -> "TrialRunner":
        """A runner like this one whose object ``obj_id`` has ``override`` over its
        parameters (e.g. another resting pose); it builds its own scenes."""
        objects = dict(self.settings.objects or {})
        objects[int(obj_id)] = {**(objects.get(int(obj_id)) or {}), **override}
        return TrialRunner(self.dataset, self.gripper, replace(self.settings, objects=objects))

    def mesh(self, obj_id: int) -> Any:
        """The object's mesh (mm), from settings.meshes or the dataset."""
        meshes = self.settings.meshes or {}
        if int(obj_id) in meshes:
            return meshes[int(obj_id)]
        if self.dataset is not None:
            if int(obj_id) not in self.dataset.models_info:
                raise InputError(f"object {obj_id} is not an object of dataset "
                                 f"{self.dataset.name!r} (no model in models_info.json)")
            return self.dataset.model_mesh(int(obj_id))
        raise InputError(f"object {obj_id}: no dataset and no mesh given")

    def object_params(self, obj_id: int) -> cfg.ObjectParams:
        override = (self.settings.objects or {}).get(int(obj_id))
        return object_params(self.params_name, int(obj_id), override, "TrialSettings.objects")

    def object_model(self, obj_id: int) -> ObjectModel:
        in_dataset = self.dataset is not None and int(obj_id) not in (self.settings.meshes or {})
        return build_object_model(self.mesh(obj_id), int(obj_id), self.object_params(obj_id),
                                  self.settings.cache_dir,
                                  self.dataset.model_path(int(obj_id)) if in_dataset else None)

    def collision_parts_cached(self, obj_id: int) -> bool:
        """False when building the object's model would first run CoACD (tens of seconds)."""
        return convex_parts_cached(self.mesh(obj_id), self.object_params(obj_id),
                                   self.settings.cache_dir)

    def scene(self, obj_id: int) -> tuple[Scene, mujoco.MjData]:
        """Compiled model and data for one object (built once, then cached)."""
        obj_id = int(obj_id)
        if obj_id not in self._scenes:
            scene = build_scene(self.object_model(obj_id), self.gripper, self.sim,
                                self.settings.gripper)
            self._scenes[obj_id] = (scene, mujoco.MjData(scene.model))
        return self._scenes[obj_id]

    def open_hand_boxes(self, obj_id: int) -> Any:
        """The open hand's collision boxes in the hand frame (as a trial starts), for the
        geometric grasp filter."""
        from .grasp_geometry import HandBoxes

        scene, data = self.scene(obj_id)
        eye = np.eye(4)
        self._reset(scene, data, GraspPlan(start=eye, pregrasp=eye, grasp=eye, lift=eye,
                                           reference_grasp=eye))
        m = scene.model
        T_hand = make_T(data.xmat[scene.hand_body].reshape(3, 3), data.xpos[scene.hand_body])
        inv = np.linalg.inv(T_hand)
        centers, rots, halves, pad = [], [], [], []
        pads = set(int(g) for g in scene.finger_geoms
                   if "pad" in (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or ""))
        for g in scene.hand_geoms:
            T = inv @ make_T(data.geom_xmat[g].reshape(3, 3), data.geom_xpos[g])
            aabb = m.geom_aabb[g]  # centre and half sizes in the geom frame (any geom type)
            centers.append(T[:3, :3] @ aabb[:3] + T[:3, 3])
            rots.append(T[:3, :3])
            halves.append(aabb[3:])
            pad.append(int(g) in pads)
        return HandBoxes(np.array(centers), np.array(rots), np.array(halves),
                         np.array(pad) if any(pad) else None, float(scene.gripper.tcp_offset))

    def geometry(self, obj_id: int) -> dict[str, list[dict[str, Any]]]:
        """Geoms per body (object, hand base, finger links) for visualisation."""
        from .scene import visual_geometry

        return visual_geometry(self.scene(obj_id)[0])

    # --- a trial --------------------------------------------------------------------
    def run(self, grasp: ReferenceGrasp, T_gt: np.ndarray, T_est: np.ndarray, *,
            record_motion_hz: float = 0.0,
            stage_hook: Callable[[str, mujoco.MjModel, mujoco.MjData], None] | None = None) -> TrialOutcome:
        """One trial of the reference grasp ``grasp`` (of its object, for this runner's
        gripper) for an estimate T_est of the object whose true pose is T_gt (camera frame,
        m). ``stage_hook(stage, model, data)``, if given, is called at the end of every
        stage (used for rendering); it must not change ``data``.
        """
        hook = stage_hook or (lambda *_: None)
        if grasp.gripper != self.gripper:
            raise InputError(f"object {grasp.obj_id}: a reference grasp for the {grasp.gripper} "
                             f"gripper given to the {self.gripper} gripper's runner")
        T_gt, T_est = check_pose(T_gt, "T_gt"), check_pose(T_est, "T_est")
        wall0 = time.perf_counter()
        ref, obj_id = grasp, grasp.obj_id
        if ref.infeasible:
            return TrialOutcome(
                success=False, fail_stage="infeasible_grasp", final_dev_m=float("nan"),
                distance_ref_m=float("nan"), distance_final_m=float("nan"), T_plan=np.eye(4),
                final_object_pose=np.eye(4), sim_time_s=0.0,
                wall_time_s=time.perf_counter() - wall0, stage_times={})
        scene, data = self.scene(obj_id)
        tr = self.sim.trial
        C = scene.obj.canonical_pose
        plan = make_plan(ref, C, T_gt, T_est, float(tr.stage0_clearance_m))
        close_ctrl = scene.gripper.close_ctrl if ref.close_ctrl is None else ref.close_ctrl
        self._reset(scene, data, plan)
        sim = _Sim(scene, data, record_motion_hz)
        rest = scene.obj.rest_height
        com_ref = (C @ np.append(scene.obj.com, 1.0))[:3]
        d_ref = float(np.linalg.norm(plan.reference_grasp[:3, 3] - com_ref))
        stage_times: dict[str, float] = {}

        # Stage 0: hand open and clear; the object settles on the table.
        sim.wait(float(tr.stage0_settle_s), MOTION_CHUNK_S)
        stage_times["stage0"] = data.time
        hook("stage0", scene.model, data)
        body = scene.object_body
        p_obj0, q_obj0 = data.xpos[body].copy(), data.xquat[body].copy()
        # the hand's YAML is the one source of the rule (no code default to drift from it)
        rule = self.gripper_config.approach_collision
        shift_max_sq = float(rule.object_shift_m) ** 2
        # turned by more than a: |q0 . q| < cos(a / 2) (unit quaternions; no matrices per check)
        cos_half_turn = float(np.cos(np.radians(float(rule.object_turn_deg)) / 2.0))
        push_max = float(rule.push_force_n)
        collided = [False]

        def check_approach() -> None:
            if collided[0]:
                return
            shift = data.xpos[body] - p_obj0
            if (shift @ shift > shift_max_sq or abs(data.xquat[body] @ q_obj0) < cos_half_turn
                    or sim.hand_push_force() > push_max):
                collided[0] = True

        # Stage I: to the pre-grasp pose, then to the grasp pose (T_plan).
        sim.move(plan.start, plan.pregrasp, float(tr.stage1_to_pregrasp_s), check_approach)
        hook("pregrasp", scene.model, data)
        sim.move(plan.pregrasp, plan.grasp, float(tr.stage1_to_grasp_s), check_approach)
        stage_times["stage1"] = data.time
        hook("stage1", scene.model, data)
        if collided[0] and rule.is_failure:
            # The plan hit the object or the table: a real controller would abort here.
            d_now = sim.hand_object_distance()
            return TrialOutcome(
                success=False, fail_stage="approach_collision", final_dev_m=abs(d_now - d_ref),
                distance_ref_m=d_ref, distance_final_m=d_now, T_plan=plan.grasp,
                final_object_pose=sim.object_pose(), sim_time_s=float(data.time),
                wall_time_s=time.perf_counter() - wall0, stage_times=stage_times,
                approach_collision=True, finger_contact=sim.finger_touches_object(),
                object_height_m=float(sim.object_centroid()[2] - rest),
                step_wall_s=sim.step_wall, motion=sim.motion)

        # Stage II: ramp the command to "closed" over the first 30%, then let the fingers settle.
        t_close = float(tr.stage2_close_s)
        ramp_steps = sim.steps(0.3 * t_close)
        open_ctrl = scene.gripper.open_ctrl
        chunk = max(1, sim.steps(MOTION_CHUNK_S))
        for k in range(0, ramp_steps, chunk):
            data.ctrl[scene.actuator] = open_ctrl + (close_ctrl - open_ctrl) * min(1.0, (k + chunk) / ramp_steps)
            sim.step(chunk)
        data.ctrl[scene.actuator] = close_ctrl
        sim.wait(0.7 * t_close, MOTION_CHUNK_S)
        check_approach_done = collided[0]
        touching = sim.finger_touches_object()
        stage_times["stage2"] = data.time
        hook("stage2", scene.model, data)

        # Stage III: lift.
        sim.move(plan.grasp, plan.lift, float(tr.stage3_lift_s))
        stage_times["stage3"] = data.time
        hook("stage3", scene.model, data)
        lift_ok, lift_height = self._judge(sim, d_ref, rest, ref.lift)

        # Hold 15 s; stop early once the object is back on the table (no way to recover) or
        # has come to rest in the hand (the hand is still, so nothing changes any more).
        on_table = lambda: sim.object_centroid()[2] < rest + 0.01  # noqa: E731
        settled = _Settled(sim, float(tr.hold_settled_window_s), HOLD_CHUNK_S,
                           float(tr.hold_settled_motion_m),
                           np.radians(float(tr.hold_settled_turn_deg)),
                           hold_end_s=float(data.time) + float(tr.hold_s),
                           deviation=lambda: abs(sim.hand_object_distance() - d_ref),
                           tolerance_m=float(tr.success_tolerance_m))
        sim.wait(float(tr.hold_s), HOLD_CHUNK_S, lambda: on_table() or settled())
        stage_times["hold"] = data.time
        hook("hold", scene.model, data)
        success, _ = self._judge(sim, d_ref, rest, ref.lift)
        d_final = sim.hand_object_distance()

        fail_stage = None
        if not success:
            if check_approach_done:
                fail_stage = "approach_collision"
            elif not touching or lift_height < 0.1 * ref.lift:
                fail_stage = "nothing_grasped"
            elif not lift_ok:
                fail_stage = "slipped_on_lift"
            else:
                fail_stage = "dropped_during_hold"
        return TrialOutcome(
            success=bool(success), fail_stage=fail_stage, final_dev_m=abs(d_final - d_ref),
            distance_ref_m=d_ref, distance_final_m=d_final, T_plan=plan.grasp,
            final_object_pose=sim.object_pose(), sim_time_s=float(data.time),
            wall_time_s=time.perf_counter() - wall0, stage_times=stage_times,
            approach_collision=check_approach_done, finger_contact=touching,
            object_height_m=float(sim.object_centroid()[2] - rest), step_wall_s=sim.step_wall,
            motion=sim.motion)

    def _judge(self, sim: _Sim, d_ref: float, rest: float, lift: float) -> tuple[bool, float]:
        """The paper's success test at this instant, and the centroid's height above rest."""
        tol = float(self.sim.trial.success_tolerance_m)
        dev = abs(sim.hand_object_distance() - d_ref)
        height = float(sim.object_centroid()[2] - rest)
        return bool(dev <= tol and height > 0.5 * lift), height

    def _reset(self, scene: Scene, data: mujoco.MjData, plan: GraspPlan) -> None:
        """Object at C, hand open at the Stage-0 pose, everything at rest."""
        model = scene.model
        mujoco.mj_resetData(model, data)
        C = scene.obj.canonical_pose
        data.qpos[scene.object_qpos:scene.object_qpos + 3] = C[:3, 3]
        data.qpos[scene.object_qpos + 3:scene.object_qpos + 7] = wxyz(C[:3, :3])
        data.qpos[scene.hand_qpos:scene.hand_qpos + 3] = plan.start[:3, 3]
        data.qpos[scene.hand_qpos + 3:scene.hand_qpos + 7] = wxyz(plan.start[:3, :3])
        data.mocap_pos[scene.mocap_id] = plan.start[:3, 3]
        data.mocap_quat[scene.mocap_id] = wxyz(plan.start[:3, :3])
        g = scene.gripper
        if g.name == "parallel":  # start with the fingers at the commanded opening
            for j in g.joints:
                jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
                data.qpos[model.jnt_qposadr[jid]] = g.open_ctrl / 2.0
        else:  # fingers at their open stops, where the preloaded springs hold them
            for j in g.joints:
                jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
                data.qpos[model.jnt_qposadr[jid]] = model.jnt_range[jid][0]
        data.ctrl[scene.actuator] = g.open_ctrl
        mujoco.mj_forward(model, data)


def param_set_name(name: str | None) -> str:
    """Which parameter set (objects/ and reference_grasps/ YAML) a dataset name uses;
    ``default`` (no files: object_defaults.yaml and synthesised grasps) for any other."""
    if not name:
        return "ycbv"
    known = {p.stem for p in (cfg.PACKAGE_DIR / "objects").glob("*.yaml")}
    if name in known:
        return name
    for k in sorted(known):  # e.g. a demo dataset "ycbv_demo" uses the ycbv parameters
        if k in str(name).lower():
            return k
    return DEFAULT_PARAM_SET  # no parameter files: object_defaults.yaml, synthesised grasps


def check_pose(T: Any, what: str) -> np.ndarray:
    """A finite 4x4 transform whose rotation part is a rotation up to se3.GT_ORTHO_TOL, else
    InputError.

    Real GT annotations are off orthonormal by that much (LM-O 9.6e-3; the dataset reader's
    limit too); the plan takes the nearest rotation (``plan.delta_world``, ``se3.rigid``).
    """
    try:
        T = np.asarray(T, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what}: not a numeric 4x4 matrix") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError(f"{what}: expected a finite 4x4 matrix, got shape {T.shape}")
    problem = rotation_problem(T[:3, :3], GT_ORTHO_TOL)
    if problem:
        raise InputError(f"{what}: the rotation part is not a rotation matrix ({problem})")
    return T
