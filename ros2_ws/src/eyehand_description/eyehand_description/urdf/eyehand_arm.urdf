<?xml version="1.0"?>
<!-- Generated from eyehand_description/config.py by "python -m eyehand_description.urdf_model"; do not edit. -->
<robot name="eyehand_arm">
  <material name="arm"><color rgba="0.85 0.85 0.8 1"/></material>
  <material name="gripper"><color rgba="0.15 0.15 0.15 1"/></material>
  <link name="base_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="20"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
    <visual><origin xyz="0 0 -0.375" rpy="0 0 0"/><geometry><cylinder radius="0.07" length="0.75"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0 0 -0.375" rpy="0 0 0"/><geometry><cylinder radius="0.07" length="0.75"/></geometry></collision>
  </link>
  <joint name="arm_joint_1" type="revolute">
    <parent link="base_link"/><child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967059728" upper="2.967059728" effort="400" velocity="3"/>
  </joint>
  <link name="link_1">
    <inertial><origin xyz="0 0 0.2" rpy="0 0 0"/><mass value="4"/><inertia ixx="0.06" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0 0 0.175" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.35"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0 0 0.175" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.35"/></geometry></collision>
    <visual><origin xyz="0 0 0.4" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.05" length="0.1"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0 0 0.4" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.05" length="0.1"/></geometry></collision>
  </link>
  <joint name="arm_joint_2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.617993878" upper="2.617993878" effort="400" velocity="3"/>
  </joint>
  <link name="link_2">
    <inertial><origin xyz="0 0 0.15" rpy="0 0 0"/><mass value="2"/><inertia ixx="0.016" ixy="0" ixz="0" iyy="0.016" iyz="0" izz="0.002"/></inertial>
    <visual><origin xyz="0 0 0.15" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.3"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0 0 0.15" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.3"/></geometry></collision>
  </link>
  <joint name="arm_joint_3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.792526803" upper="2.792526803" effort="400" velocity="3"/>
  </joint>
  <link name="link_3">
    <inertial><origin xyz="0 0 0.06" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.035"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.035"/></geometry></collision>
    <visual><origin xyz="0 0 0.06" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.12"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0 0 0.06" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.12"/></geometry></collision>
  </link>
  <joint name="arm_joint_4" type="revolute">
    <parent link="link_3"/><child link="link_4"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592654" upper="3.141592654" effort="400" velocity="3"/>
  </joint>
  <link name="link_4">
    <inertial><origin xyz="0 0 0.09" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 0.09" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.18"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0 0 0.09" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.18"/></geometry></collision>
  </link>
  <joint name="arm_joint_5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0 0 0.18" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.35619449" upper="2.35619449" effort="400" velocity="3"/>
  </joint>
  <link name="link_5">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.5"/><inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.03"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.03"/></geometry></collision>
    <visual><origin xyz="0 0 0.025" rpy="0 0 0"/><geometry><cylinder radius="0.025" length="0.05"/></geometry><material name="arm"/></visual>
    <collision><origin xyz="0 0 0.025" rpy="0 0 0"/><geometry><cylinder radius="0.025" length="0.05"/></geometry></collision>
  </link>
  <joint name="arm_joint_6" type="revolute">
    <parent link="link_5"/><child link="link_6"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592654" upper="3.141592654" effort="400" velocity="3"/>
  </joint>
  <link name="link_6">
    <inertial><origin xyz="0 0 0.052" rpy="0 0 0"/><mass value="0.4"/><inertia ixx="6.666666667e-05" ixy="0" ixz="0" iyy="0.0002833333333" iyz="0" izz="0.0003233333333"/></inertial>
    <visual><origin xyz="0 0 0.021" rpy="0 0 0"/><geometry><cylinder radius="0.025" length="0.042"/></geometry><material name="gripper"/></visual>
    <collision><origin xyz="0 0 0.021" rpy="0 0 0"/><geometry><cylinder radius="0.025" length="0.042"/></geometry></collision>
    <visual><origin xyz="0 0 0.052" rpy="0 0 0"/><geometry><box size="0.09 0.04 0.02"/></geometry><material name="gripper"/></visual>
    <collision><origin xyz="0 0 0.052" rpy="0 0 0"/><geometry><box size="0.09 0.04 0.02"/></geometry></collision>
  </link>
  <joint name="finger_left_joint" type="prismatic">
    <parent link="link_6"/><child link="finger_left"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.035" effort="40" velocity="0.2"/>
  </joint>
  <link name="finger_left">
    <inertial><origin xyz="0.005 0 0.092" rpy="0 0 0"/><mass value="0.05"/><inertia ixx="1.701666667e-05" ixy="0" ixz="0" iyy="1.541666667e-05" iyz="0" izz="2.433333333e-06"/></inertial>
    <visual><origin xyz="0.005 0 0.092" rpy="0 0 0"/><geometry><box size="0.01 0.022 0.06"/></geometry><material name="gripper"/></visual>
    <collision><origin xyz="0.005 0 0.092" rpy="0 0 0"/><geometry><box size="0.01 0.022 0.06"/></geometry></collision>
  </link>
  <joint name="finger_right_joint" type="prismatic">
    <parent link="link_6"/><child link="finger_right"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="0" upper="0.035" effort="40" velocity="0.2"/>
  </joint>
  <link name="finger_right">
    <inertial><origin xyz="-0.005 0 0.092" rpy="0 0 0"/><mass value="0.05"/><inertia ixx="1.701666667e-05" ixy="0" ixz="0" iyy="1.541666667e-05" iyz="0" izz="2.433333333e-06"/></inertial>
    <visual><origin xyz="-0.005 0 0.092" rpy="0 0 0"/><geometry><box size="0.01 0.022 0.06"/></geometry><material name="gripper"/></visual>
    <collision><origin xyz="-0.005 0 0.092" rpy="0 0 0"/><geometry><box size="0.01 0.022 0.06"/></geometry></collision>
  </link>
  <joint name="grasp_frame_joint" type="fixed">
    <parent link="link_6"/><child link="grasp_frame"/>
    <origin xyz="0 0 0.11" rpy="0 0 0"/>
  </joint>
  <link name="grasp_frame">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.001"/><inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/></inertial>
  </link>
</robot>
