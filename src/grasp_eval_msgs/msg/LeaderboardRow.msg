# One estimator's row of a (dataset, gripper) leaderboard (metrics_node.leaderboard): grasp
# success and BOP19 recall pooled over the pose pairs of the objects the run covers.

string dataset                  # BOP dataset name
string gripper                  # "parallel" or "underactuated"
string estimator                # estimator name
string source                   # "run" (this run's estimator) or "reference" (shipped, published)
uint32 n_objects                # objects pooled (of the run's)
uint32 n_trials                 # trials pooled
float64 success_rate            # 0..1, NaN when unknown
uint32 rank_success             # 1 = best; 0 = no rank (no value)
float64 ar_mssd                 # BOP19 average recall under MSSD, 0..1, NaN when unknown
float64 ar_mspd                 # BOP19 average recall under MSPD
float64 ar                      # mean of ar_mssd and ar_mspd (VSD left out: it needs depth)
uint32 rank_ar                  # 1 = best; 0 = no rank
