# Physical parameters of the LM-O study objects (BOP ids), used with the dataset's meshes.
# Where each figure comes from:
# - Geometry: the official BOP lmo models (models/obj_0000NN.ply, mm) and models_info.json;
#   sizes below are models_info's size_x x size_y x size_z, volumes are the meshes' own
#   (watertight, trimesh). BOP gives geometry only.
# - Mass: LINEMOD (Hinterstoisser et al. 2012) publishes no masses and the objects are not
#   for sale as a set, so EVERY MASS HERE IS AN ESTIMATE, not a measurement: what the object
#   is and its material (from the meshes' shapes and the LINEMOD images), a shell or a
#   typical retail weight for such an object, and the resulting effective density over the
#   mesh volume are given per object. The paper (Sec. IV-A) likewise estimates mass and
#   friction and assumes rigid objects of uniform density: the mesh volume turns the mass
#   into a uniform density, hence the centroid and inertia.
# - Friction (sliding, torsional, rolling): Coulomb coefficients of the object's surface
#   material against rubber-like finger pads, chosen inside the handbook ranges for dry
#   rubber on plastics, cardboard and painted metal (0.5-0.8; e.g. Engineering ToolBox
#   friction tables), as for ycbv.yaml; the object geoms carry priority 1 so their value is
#   the pair's friction (MuJoCo takes the larger one otherwise).
# - canonical_rpy_deg: rotation (x, y, z extrinsic, degrees) from the model frame to the sim
#   world for the canonical resting pose; the object is then lowered onto the table (its
#   lowest vertex at z = 0) and centred at x = y = 0. All eight LM-O models are z-up in
#   their natural upright pose (the ground truth of the LM-O test scene has model z along
#   the table normal for all but the egg box, which leans in part of the frames; each is a
#   stable pose of the mesh's hull, checked by its support polygon). The few-degree tilts are the settled pose
#   of the collision hulls below, measured by dropping each object on the table in this
#   simulator (2 s, hand far away) and taking its up-axis: starting there the object stays
#   still during Stage 0 (< 0.1 deg) instead of rocking onto its decimated hull facets.
#   They depend on the CoACD settings below; recompute them if those change.
#   An object without canonical_rpy_deg rests in its mesh's most stable pose, and one
#   missing from this file gets object_defaults.yaml's parameters over `defaults`.
# Hole punch (12): its file is watertight as stored but not once two near-duplicate
# vertices are merged; objects.py takes the mass properties from the mesh as stored.
dataset: lmo
defaults:
  friction: [0.6, 0.005, 0.0001]
  density_kg_m3: 400.0          # used only where no mass is given (none here)
  priority: 1
  condim: 4
coacd:                          # convex decomposition settings (part of the cache key)
  threshold: 0.05               # the ycbv settings: 4-12 parts per object, 48 vertices
  max_convex_hull: 12           # each; enough for the parts the grasps use (the can's arch
  preprocess_resolution: 40     # handle, the hole punch's lever, the driller's body) and
  resolution: 1000              # a zero-error trial in 0.1-0.7 s
  seed: 0
  decimate: true
  max_ch_vertex: 48             # fewer hull vertices (with decimate): cheaper mesh collisions
objects:
  1:
    name: ape                   # 75.9 x 77.6 x 91.8 mm, mesh 177.9 cm^3; stands upright
    # Toy monkey figure, hollow moulded plastic (PVC/ABS). Estimate ~60 g: shell of the
    # 193 cm^2 mesh surface x ~2 mm wall x ~1.3 g/cm^3 = 50 g, plus the thicker base;
    # effective density 0.34 g/cm^3 over the mesh volume.
    mass_kg: 0.060
    friction: [0.6, 0.005, 0.0001]   # hard plastic vs rubber
    canonical_rpy_deg: [2.1, -1.1, 0.0]
  5:
    name: can                   # 100.8 x 181.8 x 193.7 mm, mesh 967.3 cm^3; stands upright
    # A small watering can (LINEMOD "can"): cylinder d 100 x 117 mm, arch handle on top,
    # spout (-y) and side handle (+y); hollow moulded plastic (PE/PP), empty. Estimate
    # ~150 g: shell of the 695 cm^2 surface x ~2 mm x 0.95 g/cm^3 = 130 g, plus the solid
    # handles; effective density 0.16 g/cm^3 over the closed mesh volume.
    mass_kg: 0.150
    friction: [0.5, 0.005, 0.0001]   # polyethylene vs rubber (low end of plastics)
    canonical_rpy_deg: [0.3, 0.0, 0.0]
  6:
    name: cat                   # 67.0 x 127.6 x 117.5 mm, mesh 271.3 cm^3; stands upright
    # Toy cat figure on four legs, hollow moulded plastic. Estimate ~100 g: shell of the
    # 319 cm^2 surface x ~2.5 mm x ~1.25 g/cm^3 = 100 g; effective density 0.37 g/cm^3.
    mass_kg: 0.100
    friction: [0.6, 0.005, 0.0001]   # hard glossy plastic vs rubber
    canonical_rpy_deg: [0.4, -1.2, 0.0]
  8:
    name: driller               # 229.5 x 75.5 x 208.0 mm, mesh 931.2 cm^3; stands on its
    # battery foot. Cordless drill/driver with battery pack (motor, gearbox, Li-ion pack in
    # an ABS housing): such 10.8-14.4 V drills weigh 1.0-1.5 kg retail; estimate 1.1 kg,
    # effective density 1.18 g/cm^3. (Uniform density puts the centroid in the upper body,
    # 125 mm up; a real drill's battery lowers it.)
    mass_kg: 1.100
    friction: [0.7, 0.005, 0.0001]   # ABS housing with rubber overmould vs rubber
    canonical_rpy_deg: [-1.2, -0.4, 0.0]
  9:
    name: duck                  # 104.4 x 77.4 x 85.7 mm, mesh 244.2 cm^3; sits upright
    # Toy duck, hollow soft vinyl (PVC). Estimate ~55 g: shell of the 248 cm^2 surface x
    # ~1.7 mm x 1.3 g/cm^3 = 55 g; effective density 0.23 g/cm^3.
    mass_kg: 0.055
    friction: [0.7, 0.005, 0.0001]   # soft vinyl vs rubber grips better than hard plastic
    canonical_rpy_deg: [-0.1, -0.7, 0.0]
  10:
    name: eggbox                # 150.2 x 107.1 x 69.2 mm, mesh 680.9 cm^3; lies flat, lid up
    # Closed egg box for six eggs, moulded pulp/cardboard, empty. Such boxes weigh 30-45 g;
    # estimate 40 g, effective density 0.06 g/cm^3 over the closed mesh volume.
    mass_kg: 0.040
    friction: [0.5, 0.005, 0.0001]   # cardboard/pulp vs rubber
    canonical_rpy_deg: [-1.2, 0.1, 0.0]
  11:
    name: glue                  # 36.7 x 77.9 x 172.8 mm, mesh 256.5 cm^3; stands on its base
    # Bottle of PVA (wood) glue with nozzle cap, HDPE. Full it would be ~290 g (256.5 cm^3
    # x ~1.1 g/cm^3 plus ~20 g of bottle); estimate 200 g, about two thirds full; effective
    # density 0.78 g/cm^3.
    mass_kg: 0.200
    friction: [0.5, 0.005, 0.0001]   # HDPE vs rubber
    canonical_rpy_deg: [1.6, -3.8, 0.0]
  12:
    name: holepuncher           # 100.9 x 108.5 x 90.8 mm, mesh 217.2 cm^3 (hull 633.6); stands
    # on its base. Desk two-hole punch: base frame, punch head, lever rising to +x; steel
    # mechanism in a plastic/painted-steel body; such punches weigh 0.25-0.5 kg retail.
    # Estimate 0.35 kg, effective density 1.6 g/cm^3 over the (thin-walled) mesh volume.
    mass_kg: 0.350
    friction: [0.5, 0.005, 0.0001]   # painted steel / hard plastic vs rubber
    canonical_rpy_deg: [-0.2, 1.8, 0.0]
