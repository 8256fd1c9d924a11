# One pose estimate of one object instance in one image, paired with the ground truth it is
# judged against. Published by pose_estimate_bridge on /grasp_eval/estimates; a simulator
# worker runs the grasp trials for it. All poses are camera-from-model (x_cam = R x_model + t).

std_msgs/Header header          # stamp: the image's stamp; frame_id: the camera frame of the image

string run_id                   # evaluation run this estimate belongs to
string pose_pair_id             # estimator/dataset/scene_id/im_id/obj_id/gt_id (grasp_eval_core.ids.PosePairId; named trial_id in bags recorded before grasp_eval_msgs 0.2.0)
uint64 seq                      # 0-based index of this pose pair in the run (dataset mode order)
string assigned_worker          # simulator worker that must run it ("" = any); set by the bridge
uint32 attempt                  # 0 for the first dispatch, +1 each time it is re-dispatched after a worker was lost
string[] grippers               # grippers to run, e.g. ["parallel", "underactuated"]

string estimator                # estimator name (BOP results file METHOD, or the live topic's name)
string dataset                  # BOP dataset name, e.g. "ycbv"
uint32 scene_id                 # BOP scene id
uint32 im_id                    # BOP image id within the scene
uint32 obj_id                   # BOP object id
int32 gt_id                     # index of the GT instance in scene_gt.json (-1 if unknown)
float64 score                   # estimator confidence, unitless, any sign (NaN if not given)
float64 visib_fract             # visible fraction of the GT instance, 0..1 (-1 if unknown)
float64[9] camera_k             # camera intrinsics K, row-major, pixels

geometry_msgs/Pose estimate     # estimated pose, camera frame, metres
geometry_msgs/Pose ground_truth # ground-truth pose, camera frame, metres

# The same two poses exactly as the inputs give them (BOP convention: R row-major, t in mm).
# Real GT rotations are orthonormal only to ~1e-2 (LM-O); a Pose above is the nearest rigid
# motion of such a pose (for ROS tools and the simulator), these are what the metrics use.
# All zeros in messages recorded before these fields existed: then the Pose fields count.
float64[9] estimate_r_as_given      # estimate rotation, row-major, unitless
float64[3] estimate_t_as_given_mm   # estimate translation, mm
float64[9] ground_truth_r_as_given  # ground-truth rotation, row-major, unitless
float64[3] ground_truth_t_as_given_mm  # ground-truth translation, mm
