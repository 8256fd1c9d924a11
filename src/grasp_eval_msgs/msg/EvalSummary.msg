# Running summary of an evaluation run, published by metrics_node on /grasp_eval/summary
# (transient local: a late subscriber gets the latest one).

std_msgs/Header header          # stamp: when computed; frame_id: ""
string run_id                   # evaluation run
uint64 trials_expected          # grasp trials the run will produce (0 = unknown, e.g. live mode)
uint64 trials_done              # grasp trials with a result so far
uint64 trials_errored           # of which status == STATUS_ERROR
bool finished                   # true once the run has ended and every result is in
EvalSummaryRow[] rows           # one per (estimator, dataset, object, gripper)
