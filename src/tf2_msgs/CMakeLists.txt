# tf2_msgs is not published as a PyPI wheel; Foxglove's 3D panel needs /tf and /tf_static as
# tf2_msgs/msg/TFMessage. This builds just that message, with the upstream definition, so its
# type name and RIHS01 type hash equal the real package's (checked by a test).
cmake_minimum_required(VERSION 3.21)
project(tf2_msgs C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
