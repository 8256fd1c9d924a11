# Physical parameters of the YCB-V study objects (BOP ids), used with the dataset's meshes.
# BOP gives only geometry (mm); the paper (Sec. IV-A) estimates mass and friction and assumes
# rigid objects of uniform density. Masses: the YCB object set's published masses
# (Calli et al., "The YCB object and model set", IEEE RAM 2015 / ycbbenchmarks.com object
# list); the mesh volume turns them into a uniform density, hence inertia.
# Friction (sliding, torsional, rolling): Coulomb coefficients of printed cardboard and
# of HDPE/PET plastic against rubber-like finger pads, 0.5-1.0 in the handbook ranges
# (e.g. Engineering ToolBox friction tables); the object geoms carry priority 1 so their
# value is the pair's friction (MuJoCo takes the larger one otherwise).
# canonical_rpy_deg: rotation (x, y, z extrinsic, degrees) from the model frame to the sim
# world for the object's canonical resting pose; the object is then lowered onto the table
# (its lowest vertex at z = 0) and centred at x = y = 0.
# Every object lists its own canonical_rpy_deg: an object without one (e.g. any other
# YCB-V object) rests in its mesh's most stable pose, and one missing from this file gets
# object_defaults.yaml's parameters over this file's `defaults`.
dataset: ycbv
defaults:
  friction: [0.6, 0.005, 0.0001]
  density_kg_m3: 400.0          # used only where no mass is given
  priority: 1
  condim: 4
  # A scanned mesh whose convex hull is nowhere farther than this from its surface is
  # simulated as its hull (one part) instead of CoACD parts: the real sugar and gelatin
  # boxes are dented by at most 2.1 and 1.9 mm, and their CoACD parts stood on half their
  # base and toppled. The cracker box (7.9 mm, a dent in the face the parallel gripper
  # squeezes) and the bottles (8.5-8.7 mm, real concavities) stay split; the two cans are
  # simulated as their hulls too (below).
  convex_hull_within_mm: 3.0
coacd: &coacd                   # convex decomposition settings (part of the cache key)
  threshold: 0.05
  max_convex_hull: 12
  preprocess_resolution: 40
  resolution: 1000
  seed: 0
  decimate: true
  max_ch_vertex: 48           # fewer hull vertices (with decimate): cheaper mesh collisions
objects:
  2:
    name: 003_cracker_box       # 71.7 x 164 x 213.5 mm; stands on its 71.7 x 164 face
    mass_kg: 0.411
    friction: [0.5, 0.005, 0.0001]   # printed cardboard
    canonical_rpy_deg: [0.0, 0.0, 0.0]
    # Two parts, cut across at z = 32 mm, instead of the default settings' four upright
    # slices, which the fingers touched two at a time (25 contacts in the hold instead of
    # 10). The parts stand out of the scan by at most 4.5 mm (four slices: 3.0 mm), where
    # the upper part spans the dent in its +x face below the grasp.
    coacd: {<<: *coacd, threshold: 0.08}  # the settings above, a coarser threshold
  3:
    name: 004_sugar_box         # 49.5 x 94 x 176 mm; stands upright
    mass_kg: 0.514
    friction: [0.5, 0.005, 0.0001]
    canonical_rpy_deg: [0.0, 0.0, 0.0]
  4:
    name: 005_tomato_soup_can   # d 68 x 102 mm steel can with paper label; stands upright
    mass_kg: 0.349
    friction: [0.5, 0.005, 0.0001]
    canonical_rpy_deg: [0.0, 0.0, 0.0]
    # Its hull is within 3 mm of the scan everywhere but the recessed lid and base (6.5 mm:
    # every hull point farther than 3 mm lies on the top or bottom face), which no finger
    # touches and whose rim it stands on either way. One hull instead of 12 CoACD parts
    # makes its trials 1.5-1.8x cheaper (bench sim --dataset).
    convex_hull_within_mm: 7.0
  5:
    name: 006_mustard_bottle    # 97 x 67 x 191 mm HDPE bottle; stands upright
    mass_kg: 0.603
    friction: [0.6, 0.005, 0.0001]
    canonical_rpy_deg: [0.0, 0.0, 0.0]
  8:
    name: 009_gelatin_box       # 89 x 101 x 30 mm; stands on its 89 x 30 edge (model y up)
    mass_kg: 0.097
    friction: [0.5, 0.005, 0.0001]
    canonical_rpy_deg: [90.0, 0.0, 0.0]
  9:
    name: 010_potted_meat_can   # 102 x 60 x 84 mm; stands upright
    mass_kg: 0.370
    friction: [0.5, 0.005, 0.0001]
    canonical_rpy_deg: [0.0, 0.0, 0.0]
    convex_hull_within_mm: 6.0  # as the soup can: only its recessed lid and base (5.3 mm) are farther than 3 mm
  12:
    name: 021_bleach_cleanser   # 102 x 68 x 251 mm HDPE bottle; stands upright
    mass_kg: 1.131
    friction: [0.6, 0.005, 0.0001]
    canonical_rpy_deg: [0.0, 0.0, 0.0]
