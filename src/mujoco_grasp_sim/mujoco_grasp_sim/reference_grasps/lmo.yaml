# Reference grasps for the LM-O study objects, one per (object, gripper), at zero error.
# All coordinates are in the object's BOP model frame (mm), the object resting at its
# canonical pose (objects/lmo.yaml: every model stands z-up, tilted by at most 4 deg). Per
# grasp:
#   tcp_mm:      grasp centre (midway between the fingers' contact areas)
#   approach:    direction the hand travels on approach (the hand's +z)
#   closing:     axis along which the fingers close (the hand's y; the underactuated
#                hand's thumb sits on its -y side, the finger pair on +y)
#   standoff_mm: pre-grasp distance back along the approach
#   close:       Stage II actuator command (omitted: the gripper's full-close command)
#   lift_mm:     Stage III lift along the sim world's +z
#   calibrated_offset_mm: the part of tcp_mm a held-out calibration adopted (see ycbv.yaml)
#   infeasible:  instead of a grasp, why this gripper cannot grasp the object at all
# The hand base (flange) sits tcp_offset (gripper YAML) back along the approach from tcp.
# An (object, gripper) without an entry here gets a grasp synthesised from the mesh
# (grasp_synthesis.py; `grasp-eval plan-grasps` shows and writes them in this format).
# Designed from the meshes' geometry alone (sections, convex parts) and checked in this
# simulator at zero error with margins (`grasp-eval validate-grasps --dataset <lmo>`), for
# the largest margins the geometry allows; not fitted to any published outcome.
# Franka Hand: 80 mm stroke, pads 17 x 19 mm, the 200 x 60 mm housing 45 mm behind the pad
# centres. Only parts under ~65 mm across can be pinched with clearance, so most grasps take
# a narrow feature from above (a head, the can's arch handle, the driller's body), the
# housing stopping 5-25 mm short of the object.
# Underactuated hand: fingers 90 mm long on a 100 x 124 mm palm, bases 100 mm apart and
# spread 20 deg open: it envelops objects from above, the palm 10-30 mm above the top (up to
# 48 mm where the spread fingertips must clear the object's sides on the way down); closing pulls the object
# up against the palm by up to ~20 mm, which the 5 cm success test absorbs. `close` < 1
# (a gentler tendon pull) only for the light hollow toys and the can, which the full 60 N
# squeezes out of the fingers or swings about its handle.
dataset: lmo
grasps:
  1:   # ape 75.9 x 77.6 x 91.8 mm, upright; head a ~40 mm ball on top (z 20-46), centroid
       # below it. Parallel: pinch the head from above across y, pads at its widest.
       # Underactuated: palm 12 mm over the head, the fingers wrap the shoulders and body.
    parallel:      {tcp_mm: [0, 2, 25], approach: [0, 0, -1], closing: [0, 1, 0], standoff_mm: 60, lift_mm: 100}
    underactuated: {tcp_mm: [-3, -1, 13], approach: [0, 0, -1], closing: [0, 1, 0], close: 0.3, standoff_mm: 60, lift_mm: 100}
  5:   # can (watering can) d 100 x 117 mm body, 193.7 mm tall with the arch handle (bar
       # y 0-20, top at z 97), spout at -y, side handle at +y. The body is wider than both
       # hands; both take the arch's top bar, straight above the centroid.
       # Parallel: pads across the bar's 20 mm (closing y), tcp 25 mm under its top (pads
       # higher up, on the rounded top, squeeze the bar out upwards).
       # Underactuated: palm 16 mm over the bar so the spread fingertips clear the spout and
       # the side handle; hand turned 35 deg about z so the thumb passes beside the spout;
       # gentle pull (the full one swings the can about the bar).
    parallel:      {tcp_mm: [0, 8, 72], approach: [0, 0, -1], closing: [0, 1, 0], standoff_mm: 60, lift_mm: 100}
    underactuated: {tcp_mm: [0, 10, 68], approach: [0, 0, -1], closing: [-0.574, 0.819, 0], close: 0.3, standoff_mm: 60, lift_mm: 100}
  6:   # cat 67.0 x 127.6 x 117.5 mm on four legs; head a ~60 mm ball at y 0-55, z -5..58
       # (ears on top), over the centroid. Parallel: pinch the head from above across x at
       # its widest (z ~15); the 80 mm stroke leaves ~10 mm a side and the housing clears
       # the ears by ~5 mm, so these margins are the geometry's. Underactuated: palm over
       # the ears (13 mm), turned 30 deg so the thumb and pair wrap head and neck.
    parallel:      {tcp_mm: [0, 22, 18], approach: [0, 0, -1], closing: [1, 0, 0], standoff_mm: 60, lift_mm: 100}
    underactuated: {tcp_mm: [0, 15, 26], approach: [0, 0, -1], closing: [0.866, -0.5, 0], standoff_mm: 60, lift_mm: 100}
  8:   # driller 229.5 x 75.5 x 208 mm, upright on its battery foot: T shape, body on top
       # (y +-30, z 15-105), handle (x -50..0, y +-20) below, centroid (-13, -1, 21) in the
       # body. Both grasp the body from above, over the centroid, so it hangs stably (a
       # side grasp of the handle holds it like an inverted pendulum and it tips).
       # Parallel: across the body's 60 mm (y), housing ~7 mm over its top.
       # Underactuated: palm ~10 mm over the top, fingers wrap the body's sides and curl under.
    parallel:      {tcp_mm: [-22, 0, 62], approach: [0, 0, -1], closing: [0, 1, 0], standoff_mm: 60, lift_mm: 100}
    underactuated: {tcp_mm: [-20, 0, 65], approach: [0, 0, -1], closing: [0, 1, 0], standoff_mm: 60, lift_mm: 100}
  9:   # duck 104.4 x 77.4 x 85.7 mm, sitting; head a ~42 mm ball at (5, 0), z 0-43, beak to
       # +x, tail to -x, centroid under the head. Parallel: pinch the head from above across
       # y. Underactuated: palm 25 mm over the head, fingers wrap head and body across y;
       # gentle pull (the full one squeezes the 55 g duck out of the fingers).
    parallel:      {tcp_mm: [9, 0, 20], approach: [0, 0, -1], closing: [0, 1, 0], standoff_mm: 60, lift_mm: 100}
    underactuated: {tcp_mm: [10, 0, 23], approach: [0, 0, -1], closing: [0, 1, 0], close: 0.3, standoff_mm: 60, lift_mm: 100}
  10:  # egg box 150.2 x 107.1 x 69.2 mm lying flat, lid up.
       # Underactuated: from above, closing across the 107 mm width; the palm 48 mm over the
       # lid so the fingers (bases 100 mm apart) come down outside the box, then the
       # fingertips pinch the long sides under the lid's rim.
    parallel: {infeasible: "egg box 150 x 107 x 69 mm lying flat: its 107 and 150 mm sides exceed the Franka Hand's 80 mm stroke, and its 69 mm height would need a finger under the box on the table"}
    underactuated: {tcp_mm: [0, 0, 38], approach: [0, 0, -1], closing: [0, 1, 0], standoff_mm: 60, lift_mm: 100}
  11:  # glue bottle 36.7 x 77.9 x 172.8 mm, upright, nozzle (z 35-86) on top; centroid at
       # z -28. Both take the body across its 37 mm (x) from the +y side, slightly below
       # mid-height, approaching 20 deg downwards: the housing/palm then stays clear of the
       # table at the start pose when the approach tilts, and of the nozzle.
    parallel:      {tcp_mm: [0, 5, -10], approach: [0, -0.94, -0.342], closing: [1, 0, 0], standoff_mm: 60, lift_mm: 100}
    underactuated: {tcp_mm: [0, 10, -15], approach: [0, -0.94, -0.342], closing: [1, 0, 0], standoff_mm: 60, lift_mm: 100}
  12:  # hole punch 100.9 x 108.5 x 90.8 mm on its base; a lever plate (~11 mm thick, the full
       # width, rising 24 deg) from the back (x -45, z 0) to its free front edge (x 47,
       # z 40), open space under its front half. Nothing else is narrower than the stroke.
       # Parallel: pinch the lever's front edge across its thickness, approaching along the
       # lever from the front and above; closing tilted 35 deg from vertical (11 deg steeper
       # than the plate) so the housing's lower end stays ~25 mm above the table; 5 mm back
       # along the approach from the first design, the placement both held-out calibration
       # folds chose (docs/calibration.md).
       # Underactuated: power grasp from above across the whole punch (x): thumb behind the
       # back, the pair over the lever's front edge; palm 30 mm over the lever tip.
    parallel:      {tcp_mm: [34.1, 0, 38.7], approach: [-0.819, 0, -0.574], closing: [-0.574, 0, 0.819], standoff_mm: 60, lift_mm: 100,
                    calibrated_offset_mm: [0, 0, -5]}
    underactuated: {tcp_mm: [4, 0, 30], approach: [0, 0, -1], closing: [1, 0, 0], standoff_mm: 60, lift_mm: 100}
