# Per-object rows of the paper's Tables I (YCB-V) and II (LM-O): median rotation error (deg),
# median and 90th-percentile translation error (mm) and the success rate with each hand.
# Figures only, from the paper (Joyce et al., "Pose estimation for grasping", Sec. V).
# role: target -- an estimator whose pose pairs are not published (DOPE, NCF): its row is
#   the large-error target (large_error.py); check -- EPOS, the held-out estimator: compared,
#   never fitted. LM-O has no DOPE or NCF rows (Table II lists EPOS, GDRNPP, ZebraPose).
# success null: the paper gives none (the LM-O egg box with the Franka Hand).
rows:
  - {estimator: dope, dataset: ycbv, obj_id: 2, name: Cracker box, role: target, re_median_deg: 4.028, te_median_mm: 17.200, te_p90_mm: 66.040, success: {parallel: 0.525, underactuated: 0.850}}
  - {estimator: dope, dataset: ycbv, obj_id: 3, name: Sugar box, role: target, re_median_deg: 5.327, te_median_mm: 27.888, te_p90_mm: 66.712, success: {parallel: 0.341, underactuated: 0.610}}
  - {estimator: dope, dataset: ycbv, obj_id: 4, name: Soup can, role: target, re_median_deg: 10.213, te_median_mm: 27.145, te_p90_mm: 62.565, success: {parallel: 0.096, underactuated: 0.478}}
  - {estimator: dope, dataset: ycbv, obj_id: 5, name: Mustard bottle, role: target, re_median_deg: 26.876, te_median_mm: 22.736, te_p90_mm: 48.676, success: {parallel: 0.009, underactuated: 0.549}}
  - {estimator: dope, dataset: ycbv, obj_id: 8, name: Gelatin box, role: target, re_median_deg: 15.987, te_median_mm: 25.543, te_p90_mm: 47.534, success: {parallel: 0.569, underactuated: 0.667}}
  - {estimator: dope, dataset: ycbv, obj_id: 9, name: Potted meat can, role: target, re_median_deg: 8.188, te_median_mm: 16.831, te_p90_mm: 36.586, success: {parallel: 0.299, underactuated: 0.727}}
  - {estimator: ncf, dataset: ycbv, obj_id: 2, name: Cracker box, role: target, re_median_deg: 3.313, te_median_mm: 21.944, te_p90_mm: 42.299, success: {parallel: 0.364, underactuated: 0.620}}
  - {estimator: ncf, dataset: ycbv, obj_id: 3, name: Sugar box, role: target, re_median_deg: 2.755, te_median_mm: 16.182, te_p90_mm: 28.834, success: {parallel: 0.795, underactuated: 0.936}}
  - {estimator: ncf, dataset: ycbv, obj_id: 4, name: Soup can, role: target, re_median_deg: 12.687, te_median_mm: 34.566, te_p90_mm: 51.291, success: {parallel: 0.218, underactuated: 0.406}}
  - {estimator: ncf, dataset: ycbv, obj_id: 5, name: Mustard bottle, role: target, re_median_deg: 2.121, te_median_mm: 23.700, te_p90_mm: 33.123, success: {parallel: 0.347, underactuated: 0.507}}
  - {estimator: ncf, dataset: ycbv, obj_id: 8, name: Gelatin box, role: target, re_median_deg: 6.083, te_median_mm: 21.466, te_p90_mm: 30.599, success: {parallel: 0.587, underactuated: 0.787}}
  - {estimator: ncf, dataset: ycbv, obj_id: 9, name: Potted meat can, role: target, re_median_deg: 8.157, te_median_mm: 23.106, te_p90_mm: 49.570, success: {parallel: 0.099, underactuated: 0.398}}
  - {estimator: ncf, dataset: ycbv, obj_id: 12, name: Bleach cleanser, role: target, re_median_deg: 6.013, te_median_mm: 17.352, te_p90_mm: 44.766, success: {parallel: 0.117, underactuated: 0.747}}
  - {estimator: epos, dataset: ycbv, obj_id: 2, name: Cracker box, role: check, re_median_deg: 2.038, te_median_mm: 6.102, te_p90_mm: 20.575, success: {parallel: 0.743, underactuated: 1.000}}
  - {estimator: epos, dataset: ycbv, obj_id: 3, name: Sugar box, role: check, re_median_deg: 1.347, te_median_mm: 7.784, te_p90_mm: 18.294, success: {parallel: 0.909, underactuated: 0.992}}
  - {estimator: epos, dataset: ycbv, obj_id: 4, name: Soup can, role: check, re_median_deg: 4.279, te_median_mm: 8.772, te_p90_mm: 36.759, success: {parallel: 0.347, underactuated: 0.742}}
  - {estimator: epos, dataset: ycbv, obj_id: 5, name: Mustard bottle, role: check, re_median_deg: 3.205, te_median_mm: 4.236, te_p90_mm: 7.544, success: {parallel: 0.407, underactuated: 0.993}}
  - {estimator: epos, dataset: ycbv, obj_id: 8, name: Gelatin box, role: check, re_median_deg: 1.487, te_median_mm: 7.824, te_p90_mm: 26.228, success: {parallel: 0.920, underactuated: 0.933}}
  - {estimator: epos, dataset: ycbv, obj_id: 9, name: Potted meat can, role: check, re_median_deg: 1.978, te_median_mm: 9.159, te_p90_mm: 40.335, success: {parallel: 0.663, underactuated: 0.890}}
  - {estimator: epos, dataset: ycbv, obj_id: 12, name: Bleach cleanser, role: check, re_median_deg: 3.782, te_median_mm: 9.955, te_p90_mm: 57.802, success: {parallel: 0.090, underactuated: 0.723}}
  - {estimator: epos, dataset: lmo, obj_id: 1, name: Ape, role: check, re_median_deg: 6.276, te_median_mm: 24.997, te_p90_mm: 66.190, success: {parallel: 0.043, underactuated: 0.389}}
  - {estimator: epos, dataset: lmo, obj_id: 5, name: Can, role: check, re_median_deg: 4.553, te_median_mm: 20.478, te_p90_mm: 62.804, success: {parallel: 0.714, underactuated: 0.794}}
  - {estimator: epos, dataset: lmo, obj_id: 6, name: Cat, role: check, re_median_deg: 13.349, te_median_mm: 30.751, te_p90_mm: 76.806, success: {parallel: 0.073, underactuated: 0.452}}
  - {estimator: epos, dataset: lmo, obj_id: 8, name: Drill, role: check, re_median_deg: 3.479, te_median_mm: 15.970, te_p90_mm: 56.227, success: {parallel: 0.528, underactuated: 0.494}}
  - {estimator: epos, dataset: lmo, obj_id: 9, name: Duck, role: check, re_median_deg: 9.448, te_median_mm: 12.004, te_p90_mm: 37.394, success: {parallel: 0.314, underactuated: 0.571}}
  - {estimator: epos, dataset: lmo, obj_id: 10, name: Egg box, role: check, re_median_deg: 39.309, te_median_mm: 82.298, te_p90_mm: 918.043, success: {parallel: null, underactuated: 0.180}}
  - {estimator: epos, dataset: lmo, obj_id: 11, name: Glue, role: check, re_median_deg: 6.508, te_median_mm: 29.666, te_p90_mm: 88.713, success: {parallel: 0.405, underactuated: 0.587}}
  - {estimator: epos, dataset: lmo, obj_id: 12, name: Hole-puncher, role: check, re_median_deg: 5.316, te_median_mm: 22.048, te_p90_mm: 45.440, success: {parallel: 0.267, underactuated: 0.314}}
