# Reference grasps for the YCB-V study objects, one per (object, gripper), at zero error.
# All coordinates are in the object's BOP model frame (mm), the object resting at its
# canonical pose (objects/ycbv.yaml). Per grasp:
#   tcp_mm:      grasp centre (midway between the fingers' contact areas)
#   approach:    direction the hand travels on approach (the hand's +z)
#   closing:     axis along which the fingers close (the hand's y)
#   standoff_mm: pre-grasp distance back along the approach
#   close:       Stage II actuator command (omitted: the gripper's full-close command)
#   lift_mm:     Stage III lift along the sim world's +z
#   calibrated_offset_mm: the part of tcp_mm that a held-out calibration adopted (hand
#                frame: y along closing, z along approach); calibration.py starts from the
#                grasp without it, so a fold is never scored on a choice its own data made
# The hand base (flange) sits tcp_offset (gripper YAML) back along the approach from tcp.
# An (object, gripper) without an entry here gets a grasp synthesised from the mesh
# (grasp_synthesis.py; `grasp-eval plan-grasps` shows and writes them in this format).
# Underactuated hand: the palm stops ~10 mm short of the object (15 mm for the short potted
# meat can, whose fingertips would otherwise reach the table).
# Franka Hand: 80 mm stroke, so the box grasps close across the thin side (cracker box:
# 71.7 mm). The housing is 45 mm behind the pad centres; the reference grasps go deep, the
# housing stopping a few mm short of the object (cracker box 12 mm, sugar and gelatin box
# 10 mm, potted meat can 6 mm, soup can and mustard bottle 4 mm, bleach bottle 19 mm).
# Three Franka Hand grasps carry the placement that both held-out calibration folds chose
# on the real meshes (calibration.py, docs/calibration.md): the soup can and the mustard
# bottle 5 mm off-centre along the closing axis (their published outcomes depend on the
# side the estimate errs to), the bleach bottle 15 mm shallower (calibrated_offset_mm).
dataset: ycbv
grasps:
  2:   # cracker box 71.7 (x) x 164 (y) x 213.5 (z) mm, upright
    parallel:      {tcp_mm: [0, 0, 82], approach: [0, 0, -1], closing: [1, 0, 0], standoff_mm: 60, lift_mm: 100}
    underactuated: {tcp_mm: [0, 0, 82], approach: [0, 0, -1], closing: [1, 0, 0], standoff_mm: 60, lift_mm: 100}
  3:   # sugar box 49.5 x 94 x 176 mm, upright. The underactuated hand takes it from the side
       # (palm 10 mm short of its 94 mm face) across its 49.5 mm width: from above it holds
       # only the top 35 mm, and on the real scan's rounded top edges the box pivoted out of
       # the fingertips on the lift (a side grasp: zero-error deviation 8 mm real, 7 mm proxy).
    parallel:      {tcp_mm: [0, 0, 53], approach: [0, 0, -1], closing: [1, 0, 0], standoff_mm: 60, lift_mm: 100}
    underactuated: {tcp_mm: [0, 12, 0], approach: [0, -1, 0], closing: [1, 0, 0], standoff_mm: 60, lift_mm: 100}
  4:   # tomato soup can d 68 x 102 mm, upright
    parallel:      {tcp_mm: [5, 0, 10], approach: [0, 0, -1], closing: [1, 0, 0], standoff_mm: 60, lift_mm: 100,
                    calibrated_offset_mm: [0, 5, 0]}
    underactuated: {tcp_mm: [0, 0, 16], approach: [0, 0, -1], closing: [1, 0, 0], standoff_mm: 60, lift_mm: 100}
  5:   # mustard bottle 97 x 67 x 191 mm, upright: side grasp across its 67 mm depth
    parallel:      {tcp_mm: [8, 5, -10], approach: [-1, 0, 0], closing: [0, 1, 0], standoff_mm: 60, lift_mm: 100,
                    calibrated_offset_mm: [0, 5, 0]}
    underactuated: {tcp_mm: [14, 0, -10], approach: [-1, 0, 0], closing: [0, 1, 0], standoff_mm: 60, lift_mm: 100}
  8:   # gelatin box 89 x 101 x 30 mm, standing on its 89 x 30 edge (model y up)
    parallel:      {tcp_mm: [0, 16, 0], approach: [0, -1, 0], closing: [0, 0, 1], standoff_mm: 60, lift_mm: 100}
    underactuated: {tcp_mm: [0, 16, 0], approach: [0, -1, 0], closing: [0, 0, 1], standoff_mm: 60, lift_mm: 100}
  9:   # potted meat can 102 x 60 x 84 mm, upright: across its 60 mm depth
    parallel:      {tcp_mm: [0, 0, 3], approach: [0, 0, -1], closing: [0, 1, 0], standoff_mm: 60, lift_mm: 100}
    underactuated: {tcp_mm: [0, 0, 17], approach: [0, 0, -1], closing: [0, 1, 0], standoff_mm: 60, lift_mm: 100}
  12:  # bleach cleanser 102 x 68 x 251 mm, upright: side grasp across its 68 mm depth
    parallel:      {tcp_mm: [25, 0, -20], approach: [-1, 0, 0], closing: [0, 1, 0], standoff_mm: 60, lift_mm: 100,
                    calibrated_offset_mm: [0, 0, -15]}
    underactuated: {tcp_mm: [16, 0, -20], approach: [-1, 0, 0], closing: [0, 1, 0], standoff_mm: 60, lift_mm: 100}
