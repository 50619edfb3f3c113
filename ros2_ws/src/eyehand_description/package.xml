<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>eyehand_description</name>
  <version>0.1.0</version>
  <description>The nominal robot of the eye-hand setup, what the simulator and the learners may both know: joint names and limits, nominal geometry, image size, colours, table and reach rectangles (config), and the URDFs of the arm and the pan-tilt head written from it.</description>
  <maintainer email="eyehand@example.org">eyehand developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
