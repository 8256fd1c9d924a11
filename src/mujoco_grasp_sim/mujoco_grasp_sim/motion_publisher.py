"""A worker's trials, moving, for Foxglove: /tf frames and the scene's geoms as markers.

Each worker has its own scene frame ``<worker>/world`` beside the others under
``sim_world`` (so two workers' trials never overlap in the 3D panel), and a frame
``<worker>/<body>`` per recorded body (object, hand base, finger links). The geoms of those
bodies and the table are sent as frame-locked markers when the (object, gripper) changes.

Motions are played back by a thread of their own at `speedup` times real time (default 10:
a 20 s trial takes 2 s), so the simulator never waits for the visualisation; when trials
come faster than they can be shown, the oldest waiting motion is skipped (counted).
"""
from __future__ import annotations

import queue
import re
import threading
import time
from typing import Any

import mujoco
import numpy as np
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from std_msgs.msg import ColorRGBA
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from grasp_eval_ros.markers import mesh_marker, text_marker
from grasp_eval_ros.messages import T_to_pose
from grasp_eval_ros.topics import QOS_LATCHED, QOS_RELIABLE, TOPIC_MARKERS, TOPIC_TF, TOPIC_TF_STATIC
from grasp_eval_core.se3 import make_T, pos_quat_xyzw

WORKER_SPACING_M = 1.2  # workers' scenes side by side along y


def _transform(parent: str, child: str, T: np.ndarray, stamp: Any) -> TransformStamped:
    t = TransformStamped()
    t.header.stamp, t.header.frame_id, t.child_frame_id = stamp, parent, child
    pos, quat = pos_quat_xyzw(T)
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = map(float, pos)
    (t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
     t.transform.rotation.w) = map(float, quat)
    return t


def geom_markers(model: mujoco.MjModel, bodies: dict[int, str], ns: str) -> list[Marker]:
    """One marker per geom of the given bodies (body id -> frame), in that body's frame."""
    out: list[Marker] = []
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        if body not in bodies:
            continue
        frame = bodies[body]
        T = make_T(_quat_wxyz_to_R(model.geom_quat[g]), model.geom_pos[g])
        rgba = tuple(float(v) for v in model.geom_rgba[g])
        gtype, size = model.geom_type[g], model.geom_size[g]
        if gtype == mujoco.mjtGeom.mjGEOM_MESH:
            mid = model.geom_dataid[g]
            v0, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
            f0, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
            verts, faces = model.mesh_vert[v0:v0 + nv], model.mesh_face[f0:f0 + nf]
            out.append(mesh_marker(verts[faces.reshape(-1)], frame_id=frame, ns=ns, marker_id=g,
                                   rgba=rgba, T=T, frame_locked=True))
            continue
        m = Marker()
        m.header.frame_id, m.ns, m.id, m.action, m.frame_locked = frame, ns, g, Marker.ADD, True
        m.pose = T_to_pose(T)
        m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
        if gtype == mujoco.mjtGeom.mjGEOM_BOX:
            m.type = Marker.CUBE
            m.scale.x, m.scale.y, m.scale.z = (2 * float(s) for s in size[:3])
        elif gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
            m.type = Marker.SPHERE
            m.scale.x = m.scale.y = m.scale.z = 2 * float(size[0])
        elif gtype in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
            m.type = Marker.CYLINDER
            m.scale.x = m.scale.y = 2 * float(size[0])
            m.scale.z = 2 * float(size[1]) + (2 * float(size[0]) if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE else 0)
        elif gtype == mujoco.mjtGeom.mjGEOM_PLANE:
            m.type = Marker.CUBE  # the table: a thin slab, 1 m square
            m.scale.x = m.scale.y = 1.0
            m.scale.z = 0.002
        else:
            continue
        out.append(m)
    return out


def _quat_wxyz_to_R(q: np.ndarray) -> np.ndarray:
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, dtype=float))
    return R.reshape(3, 3)


class MotionPublisher:
    """Publishes the motion of a worker's trials (see module doc)."""

    def __init__(self, node: Node, worker: str, speedup: float = 10.0, max_waiting: int = 2) -> None:
        self.node, self.worker, self.speedup = node, worker, speedup
        self.pub_tf = node.create_publisher(TFMessage, TOPIC_TF, QOS_RELIABLE)
        self.pub_static = node.create_publisher(TFMessage, TOPIC_TF_STATIC, QOS_LATCHED)
        self.pub_markers = node.create_publisher(MarkerArray, TOPIC_MARKERS, QOS_RELIABLE)
        self.world = f"{worker}/world"
        index = int(m.group(1)) if (m := re.search(r"(\d+)$", worker)) else 0
        self.pub_static.publish(TFMessage(transforms=[_transform(
            "sim_world", self.world, make_T(np.eye(3), [0.0, WORKER_SPACING_M * index, 0.0]),
            node.get_clock().now().to_msg())]))
        self.queue: queue.Queue = queue.Queue(maxsize=max_waiting)
        self.skipped = 0
        self._scene_key: tuple | None = None
        threading.Thread(target=self._play, name="motion", daemon=True).start()

    def publish_trial(self, result: Any, outcome: Any, runner: Any, obj_id: int) -> None:
        """Queue one finished trial's motion (called from the worker's trial thread)."""
        if not outcome.motion:
            return
        scene, _ = runner.scene(obj_id)
        key = (obj_id, result.gripper)
        item = (result, outcome.motion, scene if key != self._scene_key else None)
        self._scene_key = key
        try:
            self.queue.put_nowait(item)
        except queue.Full:
            try:
                self.queue.get_nowait()
                self.skipped += 1
            except queue.Empty:
                pass
            self.queue.put_nowait(item)
            self._scene_key = None  # the skipped one may have carried the scene's geoms

    def _play(self) -> None:
        while True:
            result, motion, scene = self.queue.get()
            now = self.node.get_clock().now().to_msg
            if scene is not None:
                self._send_scene(scene, now())
            label = (f"{result.estimator} obj {result.obj_id} {result.gripper}: "
                     + ("success" if result.success else (result.fail_stage or "failure")))
            self.pub_markers.publish(MarkerArray(markers=[text_marker(
                label, frame_id=self.world, ns=f"{self.worker}/label", marker_id=0,
                position=(0.0, 0.0, 0.6))]))
            t0, t_start = time.monotonic(), motion[0][0]
            for t_sim, poses in motion:
                delay = (t_sim - t_start) / self.speedup - (time.monotonic() - t0)
                if delay > 0:
                    time.sleep(delay)
                stamp = now()
                self.pub_tf.publish(TFMessage(transforms=[
                    _transform(self.world, f"{self.worker}/{name}", T, stamp) for name, T in poses.items()]))

    def _send_scene(self, scene: Any, stamp: Any) -> None:
        model = scene.model
        names = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n): n
                 for n in ["object", scene.gripper.base_body, *scene.gripper.finger_bodies]}
        bodies = {b: f"{self.worker}/{n}" for b, n in names.items() if b >= 0}
        bodies[0] = self.world  # the world body: the table
        markers = [Marker(action=Marker.DELETEALL, ns=f"{self.worker}/scene")]
        markers[0].header.frame_id = self.world
        markers += geom_markers(model, bodies, f"{self.worker}/scene")
        for m in markers:
            m.header.stamp = stamp
        self.pub_markers.publish(MarkerArray(markers=markers))
