<?xml version="1.0"?>
<!-- Generated from eyehand_description/config.py by "python -m eyehand_description.urdf_model"; do not edit. -->
<robot name="eyehand_head">
  <material name="head"><color rgba="0.2 0.2 0.25 1"/></material>
  <link name="head_base_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="10"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0 0 -0.76" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="1.38"/></geometry><material name="head"/></visual>
    <collision><origin xyz="0 0 -0.76" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="1.38"/></geometry></collision>
  </link>
  <joint name="pan_joint" type="revolute">
    <parent link="head_base_link"/><child link="pan_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.570796327" upper="1.570796327" effort="20" velocity="6"/>
  </joint>
  <link name="pan_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.3"/><inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.0003"/></inertial>
    <visual><origin xyz="0 0 -0.055" rpy="0 0 0"/><geometry><box size="0.06 0.06 0.03"/></geometry><material name="head"/></visual>
    <collision><origin xyz="0 0 -0.055" rpy="0 0 0"/><geometry><box size="0.06 0.06 0.03"/></geometry></collision>
  </link>
  <joint name="tilt_joint" type="revolute">
    <parent link="pan_link"/><child link="tilt_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.3490658504" upper="1.483529864" effort="20" velocity="6"/>
  </joint>
  <link name="tilt_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.3"/><inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.0003"/></inertial>
    <visual><origin xyz="-0.01 0 0" rpy="0 0 0"/><geometry><box size="0.03 0.12 0.02"/></geometry><material name="head"/></visual>
    <collision><origin xyz="-0.01 0 0" rpy="0 0 0"/><geometry><box size="0.03 0.12 0.02"/></geometry></collision>
    <visual><origin xyz="0.02 0.05 0" rpy="0 0 0"/><geometry><box size="0.04 0.035 0.035"/></geometry><material name="head"/></visual>
    <collision><origin xyz="0.02 0.05 0" rpy="0 0 0"/><geometry><box size="0.04 0.035 0.035"/></geometry></collision>
    <visual><origin xyz="0.02 -0.05 0" rpy="0 0 0"/><geometry><box size="0.04 0.035 0.035"/></geometry><material name="head"/></visual>
    <collision><origin xyz="0.02 -0.05 0" rpy="0 0 0"/><geometry><box size="0.04 0.035 0.035"/></geometry></collision>
  </link>
  <joint name="left_camera_optical_joint" type="fixed">
    <parent link="tilt_link"/><child link="left_camera_optical_frame"/>
    <origin xyz="0.04 0.05 0" rpy="-1.570796327 0 -1.570796327"/>
  </joint>
  <link name="left_camera_optical_frame">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.001"/><inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/></inertial>
  </link>
  <joint name="right_camera_optical_joint" type="fixed">
    <parent link="tilt_link"/><child link="right_camera_optical_frame"/>
    <origin xyz="0.04 -0.05 0" rpy="-1.570796327 0 -1.570796327"/>
  </joint>
  <link name="right_camera_optical_frame">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.001"/><inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/></inertial>
  </link>
</robot>
