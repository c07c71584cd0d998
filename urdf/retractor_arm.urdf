<?xml version="1.0"?>
<!-- Retractor arm for the neuroretract co-simulation. Z-up, metres, kilograms, radians (REP-103).
     Zero configuration: the arm stands straight up along +Z. See README.md in this folder for
     the link chain and where every number comes from. Inertias are those of uniform solids
     with the link mass and the collision shape's dimensions. -->
<robot name="retractor_arm">
  <material name="grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="blue"><color rgba="0.20 0.35 0.70 1"/></material>
  <material name="silver"><color rgba="0.75 0.75 0.78 1"/></material>
  <material name="steel"><color rgba="0.60 0.62 0.65 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="1.216667e-02" ixy="0" ixz="0" iyy="1.216667e-02" iyz="0" izz="1.600000e-02"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.1"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.1"/></geometry>
    </collision>
  </link>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="1.750000e-03" ixy="0" ixz="0" iyy="1.750000e-03" iyz="0" izz="1.500000e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
    </collision>
  </link>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="0 0 0.13" rpy="0 0 0"/>
      <mass value="1.4"/>
      <inertia ixx="8.315417e-03" ixy="0" ixz="0" iyy="8.315417e-03" iyz="0" izz="8.575000e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.13" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.26"/></geometry>
      <material name="silver"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.13" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.26"/></geometry>
    </collision>
  </link>
  <link name="forearm_link">
    <inertial>
      <origin xyz="0 0 0.11" rpy="0 0 0"/>
      <mass value="0.9"/>
      <inertia ixx="3.832500e-03" ixy="0" ixz="0" iyy="3.832500e-03" iyz="0" izz="4.050000e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.11" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.22"/></geometry>
      <material name="silver"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.11" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.22"/></geometry>
    </collision>
  </link>
  <link name="wrist1_link">
    <inertial>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="1.733333e-04" ixy="0" ixz="0" iyy="1.733333e-04" iyz="0" izz="1.800000e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.05"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.05"/></geometry>
    </collision>
  </link>
  <link name="wrist2_link">
    <inertial>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="1.093750e-04" ixy="0" ixz="0" iyy="1.093750e-04" iyz="0" izz="9.375000e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.05"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.05"/></geometry>
    </collision>
  </link>
  <link name="tool_link">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.12"/>
      <inertia ixx="6.592000e-05" ixy="0" ixz="0" iyy="6.592000e-05" iyz="0" izz="3.840000e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.008" length="0.08"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.008" length="0.08"/></geometry>
    </collision>
  </link>
  <link name="blade">
    <inertial>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <mass value="0.0126"/>
      <inertia ixx="1.684200e-06" ixy="0" ixz="0" iyy="2.100000e-06" iyz="0" izz="4.242000e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.002 0.04"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.002 0.04"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_pan" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.97" upper="2.97" velocity="2.0" effort="30.0"/>
  </joint>
  <joint name="shoulder_lift" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" velocity="2.0" effort="40.0"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 0 0.26" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.62" upper="2.62" velocity="2.0" effort="20.0"/>
  </joint>
  <joint name="wrist_roll" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist1_link"/>
    <origin xyz="0 0 0.22" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.97" upper="2.97" velocity="3.0" effort="6.0"/>
  </joint>
  <joint name="wrist_pitch" type="revolute">
    <parent link="wrist1_link"/>
    <child link="wrist2_link"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" velocity="3.0" effort="6.0"/>
  </joint>
  <joint name="tool_roll" type="revolute">
    <parent link="wrist2_link"/>
    <child link="tool_link"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.97" upper="2.97" velocity="3.0" effort="3.0"/>
  </joint>
  <joint name="blade_mount" type="fixed">
    <parent link="tool_link"/>
    <child link="blade"/>
    <!-- blade plate centre 20 mm past the 80 mm holder rod -->
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
  </joint>
</robot>
