<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>grasp_eval_core</name>
  <version>0.1.0</version>
  <description>What every grasp_eval node shares, without ROS: errors, SE(3), study objects and grippers, the trials table, BOP dataset and results I/O, matching.</description>
  <maintainer email="grasp-eval@example.org">grasp_eval developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-trimesh</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
