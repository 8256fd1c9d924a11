"""What every grasp_eval node shares, without ROS: errors, SE(3) and units, the study objects
and grippers, the trials table, BOP dataset and results I/O, and estimate-to-ground-truth
matching."""
