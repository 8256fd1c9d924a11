<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>grasp_eval</name>
  <version>0.1.0</version>
  <description>The grasp-eval command line: starts the node graph as processes, records bags, doctor, demo.</description>
  <maintainer email="grasp-eval@example.org">grasp_eval developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>grasp_eval_msgs</exec_depend>
  <exec_depend>grasp_eval_core</exec_depend>
  <exec_depend>grasp_eval_ros</exec_depend>
  <exec_depend>pose_estimate_bridge</exec_depend>
  <exec_depend>metrics_node</exec_depend>
  <exec_depend>mujoco_grasp_sim</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>python3-foxglove-sdk</exec_depend>
  <exec_depend>python3-mujoco</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
