<?xml version="1.0"?>
<!-- A two-link arm on a linear rail, carrying a pole on an unactuated (passive) pivot at its
     flange. All motion in the x-z plane; gravity along -z. Dimensions and masses are
     representative of a small lab arm (our choice, SI units); links are modelled as uniform
     rods of radius 2 cm (I_axial = m r^2 / 2, I_transverse = m (3 r^2 + L^2) / 12). -->
<robot name="rail_arm">
  <link name="world"/>

  <joint name="rail_mount" type="fixed">
    <parent link="world"/>
    <child link="rail_base"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>
  <link name="rail_base"/>

  <!-- linear axis: the carriage rides along x -->
  <joint name="rail" type="prismatic">
    <parent link="rail_base"/>
    <child link="carriage"/>
    <axis xyz="1 0 0"/>
    <limit lower="-50" upper="50" effort="200" velocity="5"/>
  </joint>
  <link name="carriage">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.008"/>
    </inertial>
  </link>

  <!-- the shoulder motor housing, bolted to the carriage (merged into it by the import) -->
  <joint name="housing_mount" type="fixed">
    <parent link="carriage"/>
    <child link="shoulder_housing"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
  </joint>
  <link name="shoulder_housing">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0001"/>
    </inertial>
  </link>

  <joint name="shoulder" type="revolute">
    <parent link="carriage"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="4"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.01140" ixy="0" ixz="0" iyy="0.01140" iyz="0" izz="0.0003"/>
    </inertial>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="20" velocity="4"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="0 0 0.11" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.00331" ixy="0" ixz="0" iyy="0.00331" iyz="0" izz="0.00016"/>
    </inertial>
  </link>

  <!-- tool flange with the pivot bearing (merged into the forearm by the import) -->
  <joint name="flange_mount" type="fixed">
    <parent link="forearm"/>
    <child link="flange"/>
    <origin xyz="0 0 0.25" rpy="0 0 0"/>
  </joint>
  <link name="flange">
    <inertial>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.00003" ixy="0" ixz="0" iyy="0.00003" iyz="0" izz="0.00004"/>
    </inertial>
  </link>

  <!-- the passive pivot: no motor, free to turn -->
  <joint name="pole" type="continuous">
    <parent link="flange"/>
    <child link="pole_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="pole_link">
    <inertial>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.00269" ixy="0" ixz="0" iyy="0.00269" iyz="0" izz="0.00004"/>
    </inertial>
  </link>
</robot>
