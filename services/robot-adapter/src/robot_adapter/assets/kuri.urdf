<?xml version="1.0"?>
<!-- A Kuri-like home robot written for LING fleet (docs/design.md, "Kuri in simulation"):
     about 0.51 m tall and 6 kg; differential drive with wheels 0.175 m apart of radius
     0.035 m; casters front and back; base radius 0.15 m; a head that pans (+-0.78 rad) and
     tilts. Frame: x forward, y left, z up; the base origin is on the floor under the axle. -->
<robot name="kuri">
  <material name="shell"><color rgba="0.93 0.93 0.9 1"/></material>
  <material name="face"><color rgba="0.15 0.15 0.18 1"/></material>
  <material name="rubber"><color rgba="0.1 0.1 0.1 1"/></material>

  <link name="base">
    <visual>
      <origin xyz="0 0 0.19"/>
      <geometry><cylinder radius="0.15" length="0.30"/></geometry>
      <material name="shell"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.19"/>
      <geometry><cylinder radius="0.15" length="0.30"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.15"/>
      <mass value="4.6"/>
      <inertia ixx="0.060" ixy="0" ixz="0" iyy="0.060" iyz="0" izz="0.052"/>
    </inertial>
  </link>

  <link name="neck">
    <inertial>
      <mass value="0.1"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <joint name="head_pan" type="revolute">
    <parent link="base"/>
    <child link="neck"/>
    <origin xyz="0 0 0.36"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.78" upper="0.78" effort="2" velocity="1.5"/>
  </joint>

  <link name="head">
    <visual>
      <origin xyz="0 0 0.04"/>
      <geometry><sphere radius="0.11"/></geometry>
      <material name="shell"/>
    </visual>
    <visual>
      <origin xyz="0.085 0 0.05"/>
      <geometry><box size="0.04 0.14 0.05"/></geometry>
      <material name="face"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04"/>
      <geometry><sphere radius="0.11"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.04"/>
      <mass value="0.8"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/>
    </inertial>
  </link>
  <joint name="head_tilt" type="revolute">
    <parent link="neck"/>
    <child link="head"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.3" upper="0.5" effort="2" velocity="1.5"/>
  </joint>

  <link name="left_wheel">
    <visual>
      <origin rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.035" length="0.02"/></geometry>
      <material name="rubber"/>
    </visual>
    <collision>
      <origin rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.035" length="0.02"/></geometry>
    </collision>
    <inertial>
      <mass value="0.15"/>
      <inertia ixx="5e-5" ixy="0" ixz="0" iyy="9e-5" iyz="0" izz="5e-5"/>
    </inertial>
  </link>
  <joint name="left_wheel_joint" type="continuous">
    <parent link="base"/>
    <child link="left_wheel"/>
    <origin xyz="0 0.0875 0.035"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="right_wheel">
    <visual>
      <origin rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.035" length="0.02"/></geometry>
      <material name="rubber"/>
    </visual>
    <collision>
      <origin rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.035" length="0.02"/></geometry>
    </collision>
    <inertial>
      <mass value="0.15"/>
      <inertia ixx="5e-5" ixy="0" ixz="0" iyy="9e-5" iyz="0" izz="5e-5"/>
    </inertial>
  </link>
  <joint name="right_wheel_joint" type="continuous">
    <parent link="base"/>
    <child link="right_wheel"/>
    <origin xyz="0 -0.0875 0.035"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="front_caster">
    <collision><geometry><sphere radius="0.02"/></geometry></collision>
    <inertial>
      <mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/>
    </inertial>
  </link>
  <joint name="front_caster_joint" type="fixed">
    <parent link="base"/>
    <child link="front_caster"/>
    <origin xyz="0.11 0 0.02"/>
  </joint>

  <link name="back_caster">
    <collision><geometry><sphere radius="0.02"/></geometry></collision>
    <inertial>
      <mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/>
    </inertial>
  </link>
  <joint name="back_caster_joint" type="fixed">
    <parent link="base"/>
    <child link="back_caster"/>
    <origin xyz="-0.11 0 0.02"/>
  </joint>
</robot>
