<?xml version="1.0"?>
<!-- A 6R test arm as a URDF (tests/test_robot_file.py, the worked example of a URDF's drive file
     arm6u.toml): shoulder and elbow offsets, a wrist whose three axes do not meet (offsets of
     0.09 m and 0.03 m), joint frames not aligned with DH frames, inertias with products of
     inertia, one welded (fixed-joint) link. SI units. A URDF has no armature: arm6u.toml gives
     motor_Jm; <dynamics damping> is f_v n^2 of each joint. -->
<robot name="arm6u">
  <link name="base"/>
  <link name="l1">
    <inertial><origin xyz="0.01 0.02 0.05" rpy="0 0 0"/><mass value="4.0"/>
      <inertia ixx="0.030" ixy="0.001" ixz="-0.002" iyy="0.025" iyz="0.0015" izz="0.020"/></inertial>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.30" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="150" velocity="3.14"/><dynamics damping="0.66"/></joint>
  <link name="l2">
    <inertial><origin xyz="0.0 0.01 0.30" rpy="0.1 0 0"/><mass value="7.5"/>
      <inertia ixx="0.25" ixy="0.004" ixz="0.003" iyy="0.24" iyz="0.001" izz="0.02"/></inertial>
  </link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.10 0.05 0.12" rpy="0 0 0.7853981633974483"/><axis xyz="0.7071067811865476 0.7071067811865476 0"/>
    <limit lower="-3.1" upper="3.1" effort="150" velocity="3.14"/><dynamics damping="0.66"/></joint>
  <link name="l3">
    <inertial><origin xyz="0.15 0.0 0.03" rpy="0 0 0"/><mass value="3.0"/>
      <inertia ixx="0.004" ixy="-0.0008" ixz="0.002" iyy="0.05" iyz="0.0005" izz="0.05"/></inertial>
  </link>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.0 -0.02 0.60" rpy="0 0 -0.7853981633974483"/><axis xyz="0 1 0"/>
    <limit lower="-3.1" upper="3.1" effort="150" velocity="3.14"/><dynamics damping="0.66"/></joint>
  <link name="l3_motor">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.8"/>
      <inertia ixx="0.001" ixy="0.0001" ixz="0" iyy="0.001" iyz="0" izz="0.0008"/></inertial>
  </link>
  <joint name="l3_motor_weld" type="fixed"><parent link="l3"/><child link="l3_motor"/>
    <origin xyz="0.05 0 0.06" rpy="0 0 0"/></joint>
  <link name="l4">
    <inertial><origin xyz="0.12 0.0 0.0" rpy="0 0 0"/><mass value="1.6"/>
      <inertia ixx="0.002" ixy="0.0003" ixz="-0.0001" iyy="0.006" iyz="0.0002" izz="0.006"/></inertial>
  </link>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.15 0 0.08" rpy="0.2 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.1" upper="3.1" effort="28" velocity="3.14"/><dynamics damping="0.34"/></joint>
  <link name="l5">
    <inertial><origin xyz="0.02 0.0 0.0" rpy="0 0 0"/><mass value="1.1"/>
      <inertia ixx="0.0012" ixy="0.0001" ixz="0.00005" iyy="0.0011" iyz="-0.0001" izz="0.0010"/></inertial>
  </link>
  <joint name="j5" type="revolute"><parent link="l4"/><child link="l5"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.1" upper="3.1" effort="28" velocity="3.14"/><dynamics damping="0.34"/></joint>
  <link name="l6">
    <inertial><origin xyz="0.005 0.0 0.03" rpy="0 0 0"/><mass value="0.4"/>
      <inertia ixx="0.0004" ixy="0.00002" ixz="0.00003" iyy="0.0004" iyz="-0.00001" izz="0.0003"/></inertial>
  </link>
  <joint name="j6" type="revolute"><parent link="l5"/><child link="l6"/>
    <origin xyz="0.09 0.03 0" rpy="0 1.5707963267948966 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="28" velocity="3.14"/><dynamics damping="0.34"/></joint>
</robot>
