# Heartbeat of one simulator worker on /grasp_eval/workers (about 2 Hz). The bridge assigns
# pose pairs only to live workers with free slots, and re-dispatches the pose pairs of a
# worker whose heartbeat stops or whose incarnation changes (it restarted).

std_msgs/Header header          # stamp: when sent
string worker                   # worker name, unique in the graph
string incarnation              # random id of this worker process; changes when it restarts
string host                     # host name, for the operator
string[] grippers               # grippers this worker can run
uint32 capacity                 # pose pairs it accepts at once
string[] in_flight              # PoseEstimate.pose_pair_id of each pose pair it holds now
