# The run's estimators among the published ones, published once by metrics_node on
# /grasp_eval/leaderboard when the run's report is written (transient local).

std_msgs/Header header          # stamp: when computed; frame_id: ""
string run_id                   # evaluation run
LeaderboardRow[] rows           # per (dataset, gripper), ordered by rank_success
string[] disagreements          # one line per (dataset, gripper) whose two rankings disagree
