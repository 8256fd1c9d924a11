"""Topic names and QoS profiles of the graph: the one place for them (see DESIGN.md)."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Topics of the graph (see DESIGN.md). Relative names would let a user remap by namespace,
# but fixed absolute names keep bags and the Foxglove layout unambiguous.
TOPIC_POSE_ESTIMATED = "/grasp_eval/pose/estimated"
TOPIC_POSE_GROUND_TRUTH = "/grasp_eval/pose/ground_truth"
TOPIC_ESTIMATES = "/grasp_eval/estimates"
TOPIC_TRIAL_RESULTS = "/grasp_eval/trial_results"
TOPIC_TRIAL_METRICS = "/grasp_eval/trial_metrics"
TOPIC_SUMMARY = "/grasp_eval/summary"
TOPIC_LEADERBOARD = "/grasp_eval/leaderboard"
# The metrics node acknowledges each trial it has recorded (row flushed) or counted as errored.
TOPIC_TRIALS_RECORDED = "/grasp_eval/trials_recorded"
TOPIC_WORKERS = "/grasp_eval/workers"
# Each node announces there, once, that it is ready (NodeReady, latched).
TOPIC_READY = "/grasp_eval/ready"
TOPIC_RUN_STATUS = "/grasp_eval/run_status"
TOPIC_CAMERA_INFO = "/grasp_eval/camera/camera_info"
TOPIC_IMAGE = "/grasp_eval/camera/image_raw"
TOPIC_MARKERS = "/grasp_eval/markers"
TOPIC_TF = "/tf"
TOPIC_TF_STATIC = "/tf_static"
TOPIC_RUN_INFO = "/grasp_eval/run_info"

# Trial traffic: reliable and never silently overwritten. Flow control (a bounded window of
# trials in flight) keeps the queues far below Fast DDS's resource limits. The metrics node's
# acknowledgements (/grasp_eval/trials_recorded, one per result) use it too.
QOS_RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
# Latest-state topics (summary, run status, /tf_static): a late subscriber gets the last one.
QOS_LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Announcements (/grasp_eval/ready): latched like the above, but a reader keeps many: the
# samples of a keyless topic share one history, so with depth 1 a burst of announcements
# from several nodes would leave only the last.
QOS_ANNOUNCE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Visualisation streams: losing a frame is fine, blocking the simulator is not.
QOS_BEST_EFFORT = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT,
                             history=HistoryPolicy.KEEP_LAST)
