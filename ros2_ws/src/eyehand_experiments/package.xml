<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>eyehand_experiments</name>
  <version>0.1.0</version>
  <description>Experiments: the learners on the simulated robot, judged by ground truth. Foveation and eye-arm data collection (geometric, fast sensor, rendered, learned gaze), training with collection and refinement, evaluation, graspability, and the combined experiment driver eval_combined.</description>
  <maintainer email="eyehand@example.org">eyehand developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>eyehand_common</exec_depend>
  <exec_depend>eyehand_description</exec_depend>
  <exec_depend>eyehand_sim</exec_depend>
  <exec_depend>eyehand_foveation</exec_depend>
  <exec_depend>eyehand_grasp</exec_depend>
  <exec_depend>eyehand_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>
  <exec_depend>python3-joblib</exec_depend>
  <!-- sweeps on a cluster (sweep.py, the scheduler option): the pip packages dask and distributed, no rosdep key -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
