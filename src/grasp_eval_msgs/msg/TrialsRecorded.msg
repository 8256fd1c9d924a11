# Trials the metrics node has accounted for, on /grasp_eval/trials_recorded (reliable,
# volatile): each trial's row durably written (flushed) to trials.csv, or its errored result
# counted. Sent after every result it handles, also for one it already has (a re-run trial
# is acknowledged again). The bridge ends the run once every trial is acknowledged.

std_msgs/Header header          # stamp: when sent; frame_id: ""
string run_id                   # evaluation run
string[] pose_pair_ids          # PoseEstimate.pose_pair_id of each trial acknowledged
string[] grippers               # its gripper, index for index with pose_pair_ids
bool[] errored                  # index for index: true = could not run (STATUS_ERROR, counted in EvalSummary.trials_errored, not in trials.csv); false = its row is in trials.csv
