<?xml version="1.0"?>
<!-- A second, different 7-DoF serial arm (z-y-z-y-z-y-z axes, rotated joint frames), used by the tests. -->
<robot name="alt7">
  <link name="base">
    <inertial><origin xyz="0 0 0.05" rpy="0.1 0 0"/><mass value="4.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
    <visual><origin xyz="0 0 0.05"/><geometry><capsule radius="0.05" length="0.1"/></geometry></visual>
  </link>
  <link name="link1">
    <inertial><origin xyz="0 0 0.15" rpy="0.1 0 0"/><mass value="3.0"/>
      <inertia ixx="0.024375" ixy="0" ixz="0" iyy="0.024375" iyz="0" izz="0.00375"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><capsule radius="0.05" length="0.3"/></geometry></visual>
  </link>
  <link name="link2">
    <inertial><origin xyz="0 0 0.1" rpy="0.1 0 0"/><mass value="3.0"/>
      <inertia ixx="0.011875" ixy="0" ixz="0" iyy="0.011875" iyz="0" izz="0.00375"/></inertial>
    <visual><origin xyz="0 0 0.1"/><geometry><capsule radius="0.05" length="0.2"/></geometry></visual>
  </link>
  <link name="link3">
    <inertial><origin xyz="0 0 0.15" rpy="0.1 0 0"/><mass value="2.5"/>
      <inertia ixx="0.020313" ixy="0" ixz="0" iyy="0.020313" iyz="0" izz="0.003125"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><capsule radius="0.05" length="0.3"/></geometry></visual>
  </link>
  <link name="link4">
    <inertial><origin xyz="0 0 0.1" rpy="0.1 0 0"/><mass value="2.5"/>
      <inertia ixx="0.009896" ixy="0" ixz="0" iyy="0.009896" iyz="0" izz="0.003125"/></inertial>
    <visual><origin xyz="0 0 0.1"/><geometry><capsule radius="0.05" length="0.2"/></geometry></visual>
  </link>
  <link name="link5">
    <inertial><origin xyz="0 0 0.12" rpy="0.1 0 0"/><mass value="1.5"/>
      <inertia ixx="0.008137" ixy="0" ixz="0" iyy="0.008137" iyz="0" izz="0.001875"/></inertial>
    <visual><origin xyz="0 0 0.12"/><geometry><capsule radius="0.05" length="0.24"/></geometry></visual>
  </link>
  <link name="link6">
    <inertial><origin xyz="0 0 0.05" rpy="0.1 0 0"/><mass value="1.0"/>
      <inertia ixx="0.001458" ixy="0" ixz="0" iyy="0.001458" iyz="0" izz="0.00125"/></inertial>
    <visual><origin xyz="0 0 0.05"/><geometry><capsule radius="0.05" length="0.1"/></geometry></visual>
  </link>
  <link name="link7">
    <inertial><origin xyz="0 0 0.03" rpy="0.1 0 0"/><mass value="0.4"/>
      <inertia ixx="0.00037" ixy="0" ixz="0" iyy="0.00037" iyz="0" izz="0.0005"/></inertial>
    <visual><origin xyz="0 0 0.03"/><geometry><capsule radius="0.05" length="0.06"/></geometry></visual>
  </link>
  <link name="flange"/>
  <joint name="a1" type="revolute"><parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0.34" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="176" velocity="1.7"/></joint>
  <joint name="a2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.0" rpy="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.9" upper="2.9" effort="176" velocity="1.7"/></joint>
  <joint name="a3" type="revolute"><parent link="link2"/><child link="link3"/>
    <origin xyz="0 0 0.2" rpy="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="110" velocity="1.7"/></joint>
  <joint name="a4" type="revolute"><parent link="link3"/><child link="link4"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-2.9" upper="2.9" effort="110" velocity="2.2"/></joint>
  <joint name="a5" type="revolute"><parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0.2" rpy="0 0.1 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="40" velocity="2.2"/></joint>
  <joint name="a6" type="revolute"><parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0.19" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.9" upper="2.9" effort="40" velocity="3.1"/></joint>
  <joint name="a7" type="revolute"><parent link="link6"/><child link="link7"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="40" velocity="3.1"/></joint>
  <joint name="flange_joint" type="fixed"><parent link="link7"/><child link="flange"/><origin xyz="0 0 0.05" rpy="0 0 1.57"/></joint>
</robot>
