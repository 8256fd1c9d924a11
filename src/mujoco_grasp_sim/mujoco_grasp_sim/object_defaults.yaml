# Physical parameters of an object that objects/<dataset>.yaml does not give: the one source
# of every default (objects.py merges this, then the dataset file's `defaults`, then the
# object's entry, then any override; every key below must be present, and a key not below
# is an error naming the file and the key). An object of a dataset without an objects/ file,
# or one missing from its dataset's file, is simulated with exactly these values.
# `null` = from the mesh:
#   name               obj_NNNNNN
#   mass_kg            density_kg_m3 x the mesh's volume (uniform density, the paper's
#                      assumption; the centroid and inertia follow from the mesh)
#   canonical_rpy_deg  the most stable resting pose of its collision parts (the pose it
#                      most probably comes to rest in when dropped, objects.py
#                      stable_rest_rotation), then settled for 2 s on the table in the
#                      simulator (settled_rotation), as the LM-O poses were measured
name: null
mass_kg: null
# 400 kg/m^3: the effective density over the closed mesh of hollow household objects
# (plastic bottles, boxes, toys: 0.16-1.18 g/cm^3 for the study objects, objects/*.yaml)
density_kg_m3: 400.0
# Coulomb coefficients (sliding, torsional, rolling) of dry plastic or cardboard against
# rubber-like finger pads, mid-range of the handbook values (0.5-0.8) used for ycbv/lmo
friction: [0.6, 0.005, 0.0001]
canonical_rpy_deg: null
priority: 1                    # object geoms win the friction mix (see objects/ycbv.yaml)
condim: 4
convex_hull_within_mm: 0.0     # 0: a non-convex mesh is always split by CoACD
coacd:                         # the ycbv/lmo settings (a dataset file's `coacd` replaces them)
  threshold: 0.05
  max_convex_hull: 12
  preprocess_resolution: 40
  resolution: 1000
  seed: 0
  decimate: true
  max_ch_vertex: 48
