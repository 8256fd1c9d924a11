# Outcome of one simulated grasp trial (one pose pair, one gripper), published by a
# mujoco_grasp_sim worker on /grasp_eval/trial_results. Poses are in the simulator's world
# frame "sim_world" (z up, table top at z = 0), metres.

uint8 STATUS_OK = 0             # the trial ran; `success` holds the outcome
uint8 STATUS_ERROR = 1          # the trial could not run; `error` says why

std_msgs/Header header          # stamp: when the trial finished; frame_id: "sim_world"

string run_id                   # evaluation run
string trial_id                 # PoseEstimate.pose_pair_id + "/" + gripper (grasp_eval_core.ids.TrialId)
string pose_pair_id             # PoseEstimate.pose_pair_id
uint64 seq                      # PoseEstimate.seq
string worker                   # worker that ran the trial
string estimator                # as in PoseEstimate
string dataset                  # as in PoseEstimate
uint32 scene_id                 # as in PoseEstimate
uint32 im_id                    # as in PoseEstimate
uint32 obj_id                   # as in PoseEstimate
int32 gt_id                     # as in PoseEstimate
string gripper                  # "parallel" (Franka Hand) or "underactuated"

uint8 status                    # STATUS_OK or STATUS_ERROR
string error                    # why the trial could not run ("" when status == STATUS_OK)
bool success                    # picked up and held for the whole hold (paper IV-B)
string fail_stage               # "" on success, else approach_collision | nothing_grasped | slipped_on_lift | dropped_during_hold
                                #   | infeasible_grasp (no grasp exists for this object and gripper: not simulated)
float64 final_deviation         # m, | distance_final - distance_reference |
float64 distance_reference      # m, hand base to object centroid in the reference grasp
float64 distance_final          # m, hand base to object centroid after the hold
PoseEstimate pose_pair          # the pose pair this trial ran (so a result stands on its own)
geometry_msgs/Pose planned_hand_pose  # grasp hand pose of the perturbed plan (paper eq. 4), sim_world, m
geometry_msgs/Pose final_object_pose  # object pose after the hold, sim_world, m
float64 sim_time                # s, simulated time of the trial
float64 wall_time               # s, wall-clock time of the trial
