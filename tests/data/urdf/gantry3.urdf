<?xml version="1.0"?>
<!-- A gantry (two prismatic axes) carrying a pendulum on a passive continuous joint, written
     for the tests of pjnn_sym.urdf. The first joint has neither <origin> nor <axis> (URDF
     defaults: identity and (1, 0, 0)); the bob is a fixed link at the tip. -->
<robot name="gantry3">
  <link name="world"/>
  <joint name="rail_mount" type="fixed">
    <parent link="world"/>
    <child link="rail"/>
    <origin xyz="0 0 1.5" rpy="0 0 0.2"/>
  </joint>
  <link name="rail">
    <inertial>
      <mass value="20.0"/>
      <inertia ixx="1.0394695" ixy="-0.19470917" ixz="0" iyy="1.9605305" iyz="0" izz="1.5"/>
    </inertial>
  </link>

  <joint name="x" type="prismatic">
    <parent link="rail"/>
    <child link="carriage"/>
    <limit lower="-1" upper="1" effort="200" velocity="2"/>
  </joint>
  <link name="carriage">
    <inertial>
      <origin xyz="0.01 0.02 -0.03" rpy="0.2 -0.1 0.4"/>
      <mass value="2.0"/>
      <inertia ixx="0.02160021" ixy="-0.00356513" ixz="-0.00085275" iyy="0.02825425" iyz="0.00069117" izz="0.02514555"/>
    </inertial>
  </link>

  <joint name="y" type="prismatic">
    <parent link="carriage"/>
    <child link="trolley"/>
    <origin xyz="0 0 -0.1" rpy="0 0 0.3"/>
    <axis xyz="0 2 0.2"/>
    <limit lower="-1" upper="1" effort="200" velocity="2"/>
  </joint>
  <link name="trolley">
    <inertial>
      <origin xyz="-0.02 0.01 -0.04" rpy="-0.3 0.6 0.2"/>
      <mass value="1.2"/>
      <inertia ixx="0.00980796" ixy="-0.00101118" ixz="-0.00056874" iyy="0.01131644" iyz="-0.00106629" izz="0.0088756"/>
    </inertial>
  </link>

  <joint name="swing" type="continuous">
    <parent link="trolley"/>
    <child link="pendulum"/>
    <origin xyz="0.02 0 -0.05" rpy="0.1 0.2 0.3"/>
    <axis xyz="1 0.1 0"/>
  </joint>
  <link name="pendulum">
    <inertial>
      <origin xyz="0.005 -0.01 -0.3" rpy="0.25 -0.35 0.6"/>
      <mass value="0.5"/>
      <inertia ixx="0.0151456" ixy="-0.00114903" ixz="0.00144817" iyy="0.01356971" iyz="0.00481042" izz="0.00428469"/>
    </inertial>
  </link>
  <joint name="bob_joint" type="fixed">
    <parent link="pendulum"/>
    <child link="bob"/>
    <origin xyz="0 0.01 -0.6" rpy="0.7 -0.2 1.9"/>
  </joint>
  <link name="bob">
    <inertial>
      <origin xyz="0.01 0 0" rpy="0.8 -0.3 1.4"/>
      <mass value="0.8"/>
      <inertia ixx="0.00099821" ixy="2.21e-06" ixz="0.00010384" iyy="0.00118699" iyz="4.022e-05" izz="0.0010148"/>
    </inertial>
  </link>
</robot>
