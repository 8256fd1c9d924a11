"""The two grippers of the paper, built into an MjSpec from their YAML parameters.

Both hands share one frame convention (the hand frame {H}): origin at the arm flange,
+z along the fingers (the approach direction), fingers closing along +/-y. The hand base
is a free body welded to a mocap body: the open-loop policy moves the mocap body, the weld
drags the hand along (an arm's stiff pose control). Every hand body has gravcomp = 1 so
gravity cannot sag the hand off its planned path. Each hand has one actuator ("grip"),
as in the paper (one DoF for both grippers).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from . import config

GEOM_BOX = mujoco.mjtGeom.mjGEOM_BOX


@dataclass
class GripperInfo:
    """Names and commands of a gripper inside a compiled model."""

    name: str
    base_body: str
    finger_bodies: list[str]
    finger_geoms: list[str]
    hand_geoms: list[str]
    actuator: str
    open_ctrl: float
    close_ctrl: float
    tcp_offset: float
    joints: list[str] = field(default_factory=list)


def _box(body: mujoco.MjsBody, name: str, half: Any, pos: Any, rgba: Any,
         friction: Any | None = None, mass: float | None = None) -> str:
    geom = body.add_geom(name=name, type=GEOM_BOX, size=list(half), pos=list(pos), rgba=list(rgba))
    if friction is not None:
        geom.friction = list(friction)
    if mass is not None:
        geom.mass = mass
    return name


def _finish_body(body: mujoco.MjsBody) -> None:
    body.gravcomp = 1.0  # the arm carries the hand: no sag under gravity


def add_franka_hand(parent: mujoco.MjsBody, spec: mujoco.MjSpec,
                    p: config.FrankaHand) -> GripperInfo:
    """Franka Hand: two coupled slide fingers, a force-limited position servo on the width."""
    hand = parent.add_body(name="hand")
    hand.add_freejoint(name="hand_free")
    _finish_body(hand)
    h = p.hand
    hand_geoms = [_box(hand, "hand_housing", h.housing.half_size, h.housing.pos,
                       h.rgba, mass=h.mass_kg)]
    f = p.finger
    fingers, finger_geoms, joints = [], [], []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        body = hand.add_body(name=f"finger_{side}", pos=[0.0, 0.0, f.joint_z])
        _finish_body(body)
        joint = body.add_joint(name=f"finger_{side}_slide", type=mujoco.mjtJoint.mjJNT_SLIDE,
                               axis=[0.0, sign, 0.0], range=[0.0, f.travel_m],
                               damping=f.damping, armature=f.armature)
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        mirror = np.array([1.0, sign, 1.0])
        block, pad = f.block, f.pad
        # The finger's mass sits in its block; the pad is a thin massless rubber layer.
        _box(body, f"finger_{side}_block", block.half_size, mirror * block.pos, f.rgba,
             mass=f.mass_kg)
        finger_geoms.append(_box(body, f"finger_{side}_pad", pad.half_size, mirror * pad.pos,
                                 [0.1, 0.1, 0.1, 1.0], friction=pad.friction, mass=0.0))
        finger_geoms.append(f"finger_{side}_block")
        fingers.append(f"finger_{side}")
        joints.append(f"finger_{side}_slide")
    # The real fingers are geared to move together: a joint equality keeps them symmetric.
    eq = spec.add_equality(name="finger_coupling", type=mujoco.mjtEq.mjEQ_JOINT,
                           name1="finger_right_slide", name2="finger_left_slide")
    eq.data[:5] = [0.0, 1.0, 0.0, 0.0, 0.0]
    width = spec.add_tendon(name="finger_width")
    for j in joints:
        width.wrap_joint(j, 1.0)
    a = p.actuator
    act = spec.add_actuator(name="grip", target="finger_width",
                            trntype=mujoco.mjtTrn.mjTRN_TENDON)
    act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    act.gainprm[0] = a.kp
    act.biasprm[:3] = [0.0, -a.kp, -a.kv]
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.ctrlrange = [0.0, 2.0 * f.travel_m]
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-a.force_limit_n, a.force_limit_n]
    return GripperInfo(name="parallel", base_body="hand", finger_bodies=fingers,
                       finger_geoms=finger_geoms, hand_geoms=hand_geoms, actuator="grip",
                       open_ctrl=float(a.open_command), close_ctrl=0.0,
                       tcp_offset=float(p.tcp_offset_m), joints=joints)


def add_underactuated_hand(parent: mujoco.MjsBody, spec: mujoco.MjSpec,
                           p: config.UnderactuatedHand) -> GripperInfo:
    """Three two-phalanx fingers, one tendon over all six joints, preloaded return springs."""
    hand = parent.add_body(name="hand")
    hand.add_freejoint(name="hand_free")
    _finish_body(hand)
    palm = p.palm
    hand_geoms = [_box(hand, "palm", palm.half_size, palm.pos, palm.rgba,
                       mass=palm.mass_kg)]
    f = p.fingers
    hw, ht = f.link_half_width, f.link_half_thickness
    # (name, x, y, hinge axis): the thumb flexes towards +y, the pair towards -y.
    layout = [("thumb", 0.0, -f.base_y, [-1.0, 0.0, 0.0]),
              ("finger_a", f.pair_x, f.base_y, [1.0, 0.0, 0.0]),
              ("finger_b", -f.pair_x, f.base_y, [1.0, 0.0, 0.0])]
    tendon = spec.add_tendon(name="flexor")
    fingers, finger_geoms, joints = [], [], []
    for name, x, y, axis in layout:
        body = hand
        pos = [x, y, f.base_z]
        for link in ("proximal", "distal"):
            lp = getattr(f, link)
            body = body.add_body(name=f"{name}_{link}", pos=pos)
            _finish_body(body)
            joint = body.add_joint(
                name=f"{name}_{link}_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis,
                range=list(np.radians(lp.range_deg)), stiffness=lp.stiffness_nm_rad,
                springref=float(np.radians(lp.springref_deg)), damping=f.damping,
                armature=f.armature)
            joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            half_len = lp.length_m / 2.0
            finger_geoms.append(_box(body, f"{name}_{link}_link", [hw, ht, half_len],
                                     [0.0, 0.0, half_len], f.rgba,
                                     friction=f.pad_friction, mass=lp.mass_kg))
            scale = float(f.thumb_pulley_scale) if name == "thumb" else 1.0
            tendon.wrap_joint(f"{name}_{link}_hinge", scale * lp.pulley_radius_m)
            fingers.append(f"{name}_{link}")
            joints.append(f"{name}_{link}_hinge")
            pos = [0.0, 0.0, lp.length_m]
    a = p.actuator
    act = spec.add_actuator(name="grip", target="flexor", trntype=mujoco.mjtTrn.mjTRN_TENDON)
    act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    act.biastype = mujoco.mjtBias.mjBIAS_NONE
    act.gainprm[0] = a.max_tendon_force_n
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.ctrlrange = [0.0, 1.0]  # pull only: a tendon cannot push
    return GripperInfo(name="underactuated", base_body="hand", finger_bodies=fingers,
                       finger_geoms=finger_geoms, hand_geoms=hand_geoms, actuator="grip",
                       open_ctrl=0.0, close_ctrl=1.0, tcp_offset=float(p.tcp_offset_m),
                       joints=joints)


BUILDERS = {"parallel": add_franka_hand, "underactuated": add_underactuated_hand}


def add_gripper(spec: mujoco.MjSpec, gripper: str,
                override: dict[str, Any] | None = None) -> GripperInfo:
    """Add the named gripper (a free hand body) to the spec's world; return its names."""
    params = config.gripper_params(gripper, override)
    return BUILDERS[gripper](spec.worldbody, spec, params)
