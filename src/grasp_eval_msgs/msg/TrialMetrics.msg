# Pose-error metrics of one pose pair (gripper-independent), published by metrics_node on
# /grasp_eval/trial_metrics. SI units, as everywhere on topics (reports use deg and mm).

std_msgs/Header header          # stamp: when computed; frame_id: the camera frame of the image

string run_id                   # evaluation run
string pose_pair_id             # PoseEstimate.pose_pair_id (named trial_id before grasp_eval_msgs 0.2.0)
string estimator                # as in PoseEstimate
string dataset                  # as in PoseEstimate
uint32 scene_id                 # as in PoseEstimate
uint32 im_id                    # as in PoseEstimate
uint32 obj_id                   # as in PoseEstimate
int32 gt_id                     # as in PoseEstimate

float64 rotation_error          # rad, symmetry-aware (paper eq. 5-6)
float64 translation_error       # m, || t_est - t_gt ||
float64 translation_error_view  # m, | component of t_est - t_gt along the camera ray through t_gt |
float64 add_s                   # m, ADD(-S): ADI for objects with a symmetry, else ADD
float64 mssd                    # m, maximum symmetry-aware surface distance (paper eq. 7)
float64 mspd                    # px, maximum symmetry-aware projection distance (paper eq. 8)
