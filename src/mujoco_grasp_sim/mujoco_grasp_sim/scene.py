"""The sim world of one trial: table plane, one object on it, one hand, built with MjSpec."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from . import config
from .grippers import GripperInfo, add_gripper
from .objects import ObjectModel

INTEGRATORS = {"euler": mujoco.mjtIntegrator.mjINT_EULER,
               "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
               "rk4": mujoco.mjtIntegrator.mjINT_RK4}
CONES = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}


@dataclass
class Scene:
    """A compiled model and the ids the trial needs."""

    model: mujoco.MjModel
    gripper: GripperInfo
    obj: ObjectModel
    object_body: int
    hand_body: int
    mocap_id: int
    actuator: int
    object_geoms: np.ndarray
    finger_geoms: np.ndarray
    hand_geoms: np.ndarray  # every geom of the hand (housing/palm and fingers)
    table_geom: int
    object_qpos: int  # address of the object's free joint in qpos
    hand_qpos: int


def wxyz(R: np.ndarray) -> list[float]:
    """MuJoCo (w, x, y, z) quaternion of a rotation matrix."""
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return [float(w), float(x), float(y), float(z)]


def set_physics(spec: mujoco.MjSpec, physics: config.Physics) -> None:
    """Apply sim.yaml's physics options."""
    opt = spec.option
    opt.timestep = float(physics.timestep)
    opt.integrator = INTEGRATORS[physics.integrator]
    opt.cone = CONES[physics.cone]
    opt.impratio = float(physics.impratio)
    opt.noslip_iterations = int(physics.noslip_iterations)
    opt.iterations = int(physics.iterations)
    opt.ls_iterations = int(physics.ls_iterations)
    opt.gravity = list(physics.gravity)


def add_object(spec: mujoco.MjSpec, obj: ObjectModel) -> None:
    """Free object body at its canonical pose, one collision mesh per convex part."""
    C = obj.canonical_pose
    body = spec.worldbody.add_body(name="object", pos=list(C[:3, 3]), quat=wxyz(C[:3, :3]))
    body.add_freejoint(name="object_free")
    body.explicitinertial = True
    body.mass = obj.mass
    body.ipos = list(obj.com)
    I = obj.inertia
    body.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
    for k, (verts, faces) in enumerate(obj.hulls):
        spec.add_mesh(name=f"object_part{k}", uservert=np.asarray(verts, float).ravel().tolist(),
                      userface=np.asarray(faces, int).ravel().tolist())
        body.add_geom(name=f"object_part{k}", type=mujoco.mjtGeom.mjGEOM_MESH,
                      meshname=f"object_part{k}", friction=list(obj.friction),
                      priority=obj.priority, condim=obj.condim, mass=0.0,
                      rgba=[0.85, 0.55, 0.25, 1.0])


def build_scene(obj: ObjectModel, gripper: str, sim: config.SimConfig | None = None,
                gripper_override: dict[str, Any] | None = None) -> Scene:
    """Compile table + object + hand for one (object, gripper) pair."""
    sim = sim or config.sim_config()
    spec = mujoco.MjSpec()
    spec.modelname = f"{obj.name}_{gripper}"
    spec.compiler.degree = False  # every angle in the code is in radians
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_AUTO
    set_physics(spec, sim.physics)
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    spec.worldbody.add_light(name="sun", pos=[0.3, -0.5, 1.5], dir=[-0.2, 0.3, -1.0])
    spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.0, 1.0, 0.01],
                            friction=list(sim.table.friction), rgba=[0.55, 0.45, 0.35, 1.0])
    add_object(spec, obj)
    target = spec.worldbody.add_body(name="hand_target", mocap=True, pos=[0.0, 0.0, 1.0])
    info = add_gripper(spec, gripper, gripper_override)
    hand = spec.body("hand")
    hand.pos = [0.0, 0.0, 1.0]
    weld = spec.add_equality(name="hand_weld", type=mujoco.mjtEq.mjEQ_WELD,
                             objtype=mujoco.mjtObj.mjOBJ_BODY, name1="hand_target", name2="hand")
    # anchor 0, relpose identity, torquescale 1: the hand base sits exactly on the target.
    weld.data[:11] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    weld.solref = list(sim.hand_base.weld_solref)
    del target
    model = spec.compile()
    name2id = lambda kind, n: mujoco.mj_name2id(model, kind, n)  # noqa: E731
    G = mujoco.mjtObj.mjOBJ_GEOM
    object_body = name2id(mujoco.mjtObj.mjOBJ_BODY, "object")
    hand_body = name2id(mujoco.mjtObj.mjOBJ_BODY, "hand")
    hand_bodies = {hand_body} | {name2id(mujoco.mjtObj.mjOBJ_BODY, b) for b in info.finger_bodies}
    return Scene(
        model=model, gripper=info, obj=obj, object_body=object_body, hand_body=hand_body,
        mocap_id=int(model.body_mocapid[name2id(mujoco.mjtObj.mjOBJ_BODY, "hand_target")]),
        actuator=name2id(mujoco.mjtObj.mjOBJ_ACTUATOR, "grip"),
        object_geoms=np.flatnonzero(model.geom_bodyid == object_body),
        finger_geoms=np.array([name2id(G, g) for g in info.finger_geoms]),
        hand_geoms=np.flatnonzero(np.isin(model.geom_bodyid, list(hand_bodies))),
        table_geom=name2id(G, "table"),
        object_qpos=int(model.jnt_qposadr[name2id(mujoco.mjtObj.mjOBJ_JOINT, "object_free")]),
        hand_qpos=int(model.jnt_qposadr[name2id(mujoco.mjtObj.mjOBJ_JOINT, "hand_free")]))


GEOM_TYPES = {int(mujoco.mjtGeom.mjGEOM_PLANE): "plane", int(mujoco.mjtGeom.mjGEOM_BOX): "box",
              int(mujoco.mjtGeom.mjGEOM_MESH): "mesh", int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
              int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
              int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder"}


def visual_geometry(scene: Scene) -> dict[str, list[dict[str, Any]]]:
    """Per body, its geoms for visualisation (e.g. Foxglove markers), in the body frame.

    Each geom: type (box: half sizes; mesh: vertices (m) and faces), pos, quat (w, x, y, z),
    rgba. The object's entry carries its full visual mesh rather than the collision parts.
    """
    m = scene.model
    out: dict[str, list[dict[str, Any]]] = {}
    for g in range(m.ngeom):
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g])) or "world"
        if body == "world":
            continue
        kind = GEOM_TYPES.get(int(m.geom_type[g]), "other")
        item: dict[str, Any] = {"name": mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g),
                                "type": kind, "size": m.geom_size[g].tolist(),
                                "pos": m.geom_pos[g].tolist(), "quat": m.geom_quat[g].tolist(),
                                "rgba": m.geom_rgba[g].tolist()}
        if body == "object":
            if out.get("object"):
                continue  # one visual mesh for the whole object
            item.update(type="mesh", pos=[0.0, 0.0, 0.0], quat=[1.0, 0.0, 0.0, 0.0],
                        vertices=scene.obj.visual_vertices.tolist(),
                        faces=scene.obj.visual_faces.tolist())
        out.setdefault(body, []).append(item)
    return out
