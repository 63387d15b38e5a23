<?xml version="1.0"?>
<!-- qpik example 7-DOF arm: iiwa-like dimensions [m], limits [rad], [rad/s], [N m].
     No geometry: kinematics, joint limits and rough link inertias only. -->
<robot name="example_arm7">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.07875" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.01484" ixy="0" ixz="0" iyy="0.01484" iyz="0" izz="0.009"/>
    </inertial>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.1013" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.01727" ixy="0" ixz="0" iyy="0.01727" iyz="0" izz="0.0072"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0 0.1022 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.01754" ixy="0" ixz="0" iyy="0.0072" iyz="0" izz="0.01754"/>
    </inertial>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.1077" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.01431" ixy="0" ixz="0" iyy="0.01431" iyz="0" izz="0.0054"/>
    </inertial>
  </link>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.09225" rpy="0 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="0.01009" ixy="0" ixz="0" iyy="0.01009" iyz="0" izz="0.00486"/>
    </inertial>
  </link>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.1077" rpy="0 0 0"/>
      <mass value="1.7"/>
      <inertia ixx="0.008109" ixy="0" ixz="0" iyy="0.008109" iyz="0" izz="0.00306"/>
    </inertial>
  </link>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.0405" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.002604" ixy="0" ixz="0" iyy="0.002604" iyz="0" izz="0.00324"/>
    </inertial>
  </link>
  <link name="link7">
    <inertial>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0003206" ixy="0" ixz="0" iyy="0.0003206" iyz="0" izz="0.00054"/>
    </inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" velocity="1.4835" effort="320"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.2025" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0944" upper="2.0944" velocity="1.4835" effort="320"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0.2045 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" velocity="1.7453" effort="176"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.2155" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.0944" upper="2.0944" velocity="1.309" effort="176"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.1845" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" velocity="2.2689" effort="110"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.2155" rpy="0 0 1.5707963267948966"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.0944" upper="2.0944" velocity="2.3562" effort="40"/>
  </joint>
  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0 0.081" rpy="0 0 -1.5707963267948966"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543" upper="3.0543" velocity="2.3562" effort="40"/>
  </joint>
  <link name="flange"/>
  <joint name="flange_joint" type="fixed">
    <parent link="link7"/>
    <child link="flange"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
  <!-- tool centre point: 0.12 m beyond the flange, tilted 30 deg, turned -45 deg -->
  <link name="tool"/>
  <joint name="tool_joint" type="fixed">
    <parent link="flange"/>
    <child link="tool"/>
    <origin xyz="0 0 0.12" rpy="0 0.5235987755982988 -0.7853981633974483"/>
  </joint>
</robot>
