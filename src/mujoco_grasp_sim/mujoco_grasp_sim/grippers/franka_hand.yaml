# Franka Hand (parallel gripper), the paper's parallel gripper (Haddadin et al. 2022).
# Hand frame: origin at the arm flange, +z along the fingers (the approach direction),
# fingers move along +/-y. Sources: franka_description (hand.urdf: finger joints 0.0584 m
# from the flange, TCP 0.1034 m, finger travel 0-0.04 m each, hand 0.73 kg in the public
# MuJoCo model, 0.654 kg in Franka's URDF; fingers 0.015-0.029 kg); Franka datasheet:
# 70 N continuous grip force (140 N peak). The flange-to-fingertip-centre distance of
# ~0.21 m quoted for the hand includes the 0.107 m flange link (link7 -> link8); our base
# frame is the flange itself, so the grasp centre is 0.1034 m from it.
name: parallel
hand:
  mass_kg: 0.73
  housing:                     # box half sizes and centre (m) in the hand frame
    half_size: [0.030, 0.100, 0.028]
    pos: [0.0, 0.0, 0.030]
  rgba: [0.9, 0.9, 0.9, 1.0]
finger:
  mass_kg: 0.029               # Franka URDF value (MuJoCo model: 0.015)
  joint_z: 0.0584              # finger joint origin along hand z
  travel_m: 0.04               # each finger: 0 (closed) .. 0.04 (open)
  block:                       # finger body, outside the pad, in the finger frame
    half_size: [0.0105, 0.008, 0.027]
    pos: [0.0, 0.012, 0.027]
  pad:                         # rubber pad on the inner face (touches the object)
    half_size: [0.0085, 0.002, 0.0095]
    pos: [0.0, 0.002, 0.045]
    friction: [1.0, 0.005, 0.0001]
  damping: 2.0                 # N s/m, joint damping
  armature: 0.01               # kg, reflected rotor inertia of the drive (stabilises the pad)
  rgba: [0.2, 0.2, 0.2, 1.0]
actuator:
  # Position servo on the opening width (tendon q_left + q_right), force-saturated at the
  # continuous grip force: closing on an object squeezes it with ~70 N. The servo is stiff
  # (saturates within 7 mm) unlike the ~100 N/m servo of public MuJoCo models.
  kp: 10000.0                  # N/m
  kv: 100.0                    # N s/m
  force_limit_n: 70.0
  open_command: 0.08           # m, commanded opening width (fully open)
tcp_offset_m: 0.1034           # flange -> grasp centre (between the pad centres)
approach_collision:
  # Before Stage II the object moved (or turned) more than this, or the hand pushed on the
  # object or the table harder than push_force_n. Calibrated against the published
  # outcomes (calibration.py): the authors' parallel-gripper results fail sharply once a
  # finger would land on the object, which a hard "collision = failure" rule reproduces
  # better (per-trial agreement 0.74 -> 0.78 on the parallel subsample) than letting the
  # rigid fingers shove the object into the grasp.
  object_shift_m: 0.003
  object_turn_deg: 3.0
  push_force_n: 5.0
  # true: the trial fails and stops at the end of Stage I (a real controller would abort);
  # false: label only, the trial runs on and the paper's distance test alone decides.
  is_failure: true
