# Tendon-driven underactuated hand in the family of Chen et al. 2020 (T-RO, "design case
# III"; its exact dimensions are not public). The family: one motor pulls a tendon that
# flexes every joint through pulleys (tendon coefficients = pulley radii), preloaded
# torsional springs extend the fingers, the hand adapts passively to the object's shape.
# Chosen layout: three fingers of two phalanges each, two fingers on one side (at x = +/-s)
# and one opposing thumb in the middle, all flexing in the y-z plane (like the Robotiq
# 3-finger / Barrett layouts), which gives an enveloping, self-centring grasp.
# Hand frame: origin at the flange (back of the palm), +z along the fingers (approach),
# fingers close along +/-y.
name: underactuated
palm:
  mass_kg: 0.45
  half_size: [0.050, 0.062, 0.020]
  pos: [0.0, 0.0, 0.020]       # palm surface at z = 0.04
  rgba: [0.75, 0.75, 0.8, 1.0]
fingers:
  base_z: 0.040                # proximal joints on the palm surface
  base_y: 0.050                # thumb at y = -base_y, the pair at y = +base_y
  # The single tendon gives every joint the same torque per pulley radius: the thumb faces
  # two fingers, so its pulleys are twice as large, which balances the squeeze (otherwise
  # the pair pushes the object and the thumb away).
  thumb_pulley_scale: 2.0
  pair_x: 0.030                # the two paired fingers at x = +/-pair_x
  link_half_width: 0.010       # phalanx box half size along x (finger width 20 mm)
  link_half_thickness: 0.008   # half size along y
  proximal:
    length_m: 0.050
    mass_kg: 0.030
    range_deg: [-20.0, 100.0]  # rest at -20 deg (spread open), flexes to 100 deg
    pulley_radius_m: 0.010     # tendon coefficient
    stiffness_nm_rad: 0.06     # return spring
    springref_deg: -60.0       # outside the range: preload at the open stop
  distal:
    length_m: 0.040
    mass_kg: 0.020
    range_deg: [0.0, 100.0]
    pulley_radius_m: 0.007
    stiffness_nm_rad: 0.10     # stiffer, larger preload per pulley radius: the proximal
    springref_deg: -60.0       # phalanx closes first (tendon 4 N vs 15 N), the distal wraps after
  damping: 0.02                # N m s/rad per joint
  armature: 0.0005             # kg m^2
  pad_friction: [1.0, 0.005, 0.0001]
  rgba: [0.25, 0.3, 0.35, 1.0]
actuator:
  # Pull-only tendon force (N), ctrl in [0, 1] of the maximum (no push: a tendon).
  max_tendon_force_n: 60.0
tcp_offset_m: 0.085            # flange -> grasp centre: 45 mm beyond the palm (fingers reach 90 mm)
approach_collision:
  # The same thresholds as the Franka Hand's, but a label only: the fingers are sprung
  # open and give way, so a fingertip that lands on the object nudges it and the closure
  # still decides (the paper's reason for the hand: compliance that tolerates pose error).
  # Chosen on the paper's DOPE/NCF rows (docs/calibration.md, "The approach rule of the
  # underactuated hand"): YCB-V rows within 0.15 of the published rate 4 -> 7 of 13 (mean
  # gap 0.192 -> 0.168); checked where nothing was chosen: EPOS rows 5 -> 7 of 7,
  # per-trial agreement on the accurate estimators' LM-O trials 0.78 / 0.75 -> 0.81 / 0.81,
  # YCB-V 1.00 / 0.95 -> 1.00 / 0.94.
  object_shift_m: 0.003
  object_turn_deg: 3.0
  push_force_n: 5.0
  is_failure: false
