cmake_minimum_required(VERSION 3.21)
project(grasp_eval_msgs C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PoseEstimate.msg"
  "msg/GraspTrialResult.msg"
  "msg/TrialMetrics.msg"
  "msg/EvalSummaryRow.msg"
  "msg/EvalSummary.msg"
  "msg/WorkerStatus.msg"
  "msg/RunStatus.msg"
  "msg/TrialsRecorded.msg"
  "msg/LeaderboardRow.msg"
  "msg/Leaderboard.msg"
  "msg/NodeReady.msg"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
