<?xml version="1.0"?>
<!-- A 7-DoF anthropomorphic arm modelled after the SARCOS arm (human scale).
     Joint order as in the SARCOS data: shoulder flexion-extension, shoulder
     abduction-adduction, humeral rotation, elbow, wrist rotation, wrist
     flexion-extension, wrist abduction-adduction. Units: m, kg, kg m^2, rad, rad/s, N m.
     At q = 0 the arm hangs straight down from the shoulder (the torso frame origin).
     Calibrated against the real SARCOS sample (`harness calibrate
     scenarios/sarcos_calibrated.toml`): models/sarcos7.urdf with every moving
     link's mass and inertia times 1.6 and the hand's times 2.0, the geometry
     unchanged. Reason: under motion whose position, velocity and acceleration
     spread match the sample's, the light arm's joint torques spread 0.45-0.67
     of the sample's on every joint, so the real arm is heavier; the hand
     carries the sample's wrist-abduction torque. The torso is fixed to the
     world. Inertias are those of solid rods and spheres, scaled. -->
<robot name="sarcos7_calibrated">
  <link name="torso">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="8.0"/>
      <inertia ixx="0.135467" ixy="0" ixz="0" iyy="0.135467" iyz="0" izz="0.0576"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.22" rpy="0 0 0"/>
      <geometry><box size="0.24 0.30 0.40"/></geometry>
    </visual>
  </link>
  <link name="shoulder_pitch_link">
    <inertial>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <mass value="0.64"/>
      <inertia ixx="0.0009216" ixy="0" ixz="0" iyy="0.0009216" iyz="0" izz="0.0009216"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </visual>
  </link>
  <link name="shoulder_roll_link">
    <inertial>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <mass value="0.64"/>
      <inertia ixx="0.0009216" ixy="0" ixz="0" iyy="0.0009216" iyz="0" izz="0.0009216"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </visual>
  </link>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <mass value="8"/>
      <inertia ixx="0.065" ixy="0" ixz="0" iyy="0.065" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.30"/></geometry>
    </visual>
  </link>
  <link name="forearm">
    <inertial>
      <origin xyz="0 0 -0.08" rpy="0 0 0"/>
      <mass value="4.16"/>
      <inertia ixx="0.0109807" ixy="0" ixz="0" iyy="0.0109807" iyz="0" izz="0.004212"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.16"/></geometry>
    </visual>
  </link>
  <link name="wrist_link">
    <inertial>
      <origin xyz="0 0 -0.08" rpy="0 0 0"/>
      <mass value="2.08"/>
      <inertia ixx="0.00526933" ixy="0" ixz="0" iyy="0.00526933" iyz="0" izz="0.001664"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.16"/></geometry>
    </visual>
  </link>
  <link name="wrist_pitch_link">
    <inertial>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <mass value="0.32"/>
      <inertia ixx="0.0001152" ixy="0" ixz="0" iyy="0.0001152" iyz="0" izz="0.0001152"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
    </visual>
  </link>
  <link name="hand">
    <inertial>
      <origin xyz="0 0 -0.07" rpy="0 0 0"/>
      <mass value="3"/>
      <inertia ixx="0.006" ixy="0" ixz="0" iyy="0.0052" iyz="0" izz="0.0018"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.07" rpy="0 0 0"/>
      <geometry><box size="0.08 0.04 0.14"/></geometry>
    </visual>
  </link>
  <link name="tool"/>
  <joint name="shoulder_flexion" type="revolute">
    <parent link="torso"/>
    <child link="shoulder_pitch_link"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.2" upper="2.6" effort="150" velocity="6.0"/>
  </joint>
  <joint name="shoulder_abduction" type="revolute">
    <parent link="shoulder_pitch_link"/>
    <child link="shoulder_roll_link"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.2" upper="0.4" effort="150" velocity="6.0"/>
  </joint>
  <joint name="humeral_rotation" type="revolute">
    <parent link="shoulder_roll_link"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.3" upper="1.3" effort="80" velocity="6.0"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0 0 -0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="2.6" effort="100" velocity="6.0"/>
  </joint>
  <joint name="wrist_rotation" type="revolute">
    <parent link="forearm"/>
    <child link="wrist_link"/>
    <origin xyz="0 0 -0.16" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="1.6" effort="15" velocity="8.0"/>
  </joint>
  <joint name="wrist_flexion" type="revolute">
    <parent link="wrist_link"/>
    <child link="wrist_pitch_link"/>
    <origin xyz="0 0 -0.16" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.2" upper="1.2" effort="15" velocity="8.0"/>
  </joint>
  <joint name="wrist_abduction" type="revolute">
    <parent link="wrist_pitch_link"/>
    <child link="hand"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.7" upper="0.9" effort="15" velocity="8.0"/>
  </joint>
  <!-- end-effector (tool centre point) frame, 12 cm beyond the wrist -->
  <joint name="tool_joint" type="fixed">
    <parent link="hand"/>
    <child link="tool"/>
    <origin xyz="0 0 -0.12" rpy="0 0 0"/>
  </joint>
</robot>
