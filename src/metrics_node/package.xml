<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>metrics_node</name>
  <version>0.1.0</version>
  <description>Symmetry-aware pose-error metrics, grasp-success aggregation, AUC, tables and plots, and the metrics node.</description>
  <maintainer email="grasp-eval@example.org">grasp_eval developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>grasp_eval_msgs</exec_depend>
  <exec_depend>grasp_eval_core</exec_depend>
  <exec_depend>grasp_eval_ros</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
