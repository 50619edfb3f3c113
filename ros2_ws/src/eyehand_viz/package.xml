<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>eyehand_viz</name>
  <version>0.1.0</version>
  <description>The eyehand graph (or a recorded bag) over the Foxglove WebSocket protocol (foxglove-sdk): stereo images with annotations, a 3D scene with the robot from its URDF, gaze rays, ghost arms of the recalled postures, the trial table.</description>
  <maintainer email="eyehand@example.org">eyehand developers</maintainer>
  <license>Apache-2.0</license>

  <!-- a node through eyehand_common.node, which imports rclpy for it -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>eyehand_common</exec_depend>
  <exec_depend>eyehand_description</exec_depend>
  <exec_depend>eyehand_foveation</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- foxglove-sdk (PyPI, pinned in requirements.txt); no rosdep key -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
