# Aggregate of one cell: (estimator, dataset, object, gripper), as in the paper's Tables I-III.

string estimator                # estimator name
string dataset                  # BOP dataset name
uint32 obj_id                   # BOP object id
string gripper                  # "parallel" or "underactuated"
uint32 n                        # trials in the cell with an outcome
float64 rotation_error_median   # rad
float64 translation_error_median  # m
float64 translation_error_p90   # m, 90th percentile
float64 add_s_median            # m
float64 mssd_median             # m
float64 mspd_median             # px
float64 success_rate            # 0..1
float64 auc_rotation_error      # area under the cumulative failure-rate curve (paper Table III), 0..100
float64 auc_translation_error   # as above, for translation error
float64 auc_add_s               # as above, for ADD(-S)
float64 auc_mssd                # as above, for MSSD
