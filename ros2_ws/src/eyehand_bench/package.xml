<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>eyehand_bench</name>
  <version>0.1.0</version>
  <description>The eyehand benchmark suite: every figure a ratio against an anchor measured side by side in the same run (transport against bare rclpy, the real nodes' image-to-command latency, sim_node against its raw loops, the learners against scikit-learn, scaling), with plots and a ratio table.</description>
  <maintainer email="eyehand@example.org">eyehand developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>eyehand_common</exec_depend>
  <exec_depend>eyehand_description</exec_depend>
  <exec_depend>eyehand_sim</exec_depend>
  <exec_depend>eyehand_foveation</exec_depend>
  <exec_depend>eyehand_grasp</exec_depend>
  <exec_depend>eyehand_experiments</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
