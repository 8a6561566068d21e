<?xml version="1.0"?>
<!-- A four-joint arm (revolute, prismatic, continuous, passive revolute) written for the tests
     of pjnn_sym.urdf: joint origins with all three angles non-zero (two near pitch = +-pi/2),
     unnormalised axes, rotated inertial frames with full inertia tensors, and fixed joints at
     the base, in the middle, as a side branch and at the tip. No meshes. -->
<robot name="Arm Four-1">
  <link name="world"/>

  <joint name="world_to_pedestal" type="fixed">
    <parent link="world"/>
    <child link="pedestal"/>
    <origin xyz="0.1 -0.05 0.02" rpy="0.02 -0.03 0.4"/>
  </joint>
  <link name="pedestal">
    <inertial>
      <origin xyz="0 0 0.15" rpy="0.3 0.2 0.1"/>
      <mass value="12.0"/>
      <inertia ixx="0.49536888" ixy="0.00247207" ixz="-0.02151441" iyy="0.58390712" iyz="0.05345793" izz="0.420724"/>
    </inertial>
    <visual><geometry><mesh filename="package://nowhere/meshes/pedestal.stl"/></geometry></visual>
  </link>

  <joint name="base_sensor_joint" type="fixed">
    <parent link="world"/>
    <child link="base_sensor"/>
    <origin xyz="0.3 0.2 0.0" rpy="0 0 1.0"/>
  </joint>
  <link name="base_sensor">
    <inertial>
      <mass value="0.2"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/>
    </inertial>
  </link>

  <joint name="1st-yaw" type="revolute">
    <parent link="pedestal"/>
    <child link="link1"/>
    <origin xyz="0.05 -0.02 0.3" rpy="0.3 -0.2 0.5"/>
    <axis xyz="0.1 0.2 2.0"/>
    <limit lower="-3.0" upper="3.0" effort="50" velocity="2"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.02 0.03 0.12" rpy="0.1 0.2 -0.3"/>
      <mass value="3.1"/>
      <inertia ixx="0.01959075" ixy="0.00147028" ixz="0.00042243" iyy="0.01779284" iyz="0.00304388" izz="0.01361641"/>
    </inertial>
    <visual><geometry><mesh filename="meshes/missing_link1.dae"/></geometry></visual>
  </link>

  <joint name="slide.2" type="prismatic">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.1 0.05 0.2" rpy="0.4 1.5707963 -0.7"/>
    <axis xyz="1 1 0"/>
    <limit lower="-0.5" upper="0.5" effort="100" velocity="1"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.15 -0.02 0.01" rpy="-0.5 0.3 0.8"/>
      <mass value="1.7"/>
      <inertia ixx="0.0128933" ixy="-0.00096544" ixz="0.00165766" iyy="0.00982977" iyz="0.00055204" izz="0.01127692"/>
    </inertial>
  </link>

  <joint name="camera_mount" type="fixed">
    <parent link="link2"/>
    <child link="camera_link"/>
    <origin xyz="0.05 0.08 0.02" rpy="1.2 -0.4 0.3"/>
  </joint>
  <link name="camera_link">
    <inertial>
      <origin xyz="0.01 0 0.005" rpy="0.9 0.1 -0.4"/>
      <mass value="0.25"/>
      <inertia ixx="0.00039628" ixy="1.46e-06" ixz="-3.981e-05" iyy="0.00042621" iyz="-8.837e-05" izz="0.00037751"/>
    </inertial>
  </link>
  <joint name="camera_optical_joint" type="fixed">
    <parent link="camera_link"/>
    <child link="camera_optical"/>
    <origin xyz="0 0 0" rpy="-1.5707963 0 -1.5707963"/>
  </joint>
  <link name="camera_optical"/>

  <joint name="elbow_offset" type="fixed">
    <parent link="link2"/>
    <child link="link2b"/>
    <origin xyz="0.3 0 0.02" rpy="0.2 -0.6 1.1"/>
  </joint>
  <link name="link2b">
    <inertial>
      <origin xyz="0.03 0.01 -0.02" rpy="0.3 0.8 -0.2"/>
      <mass value="0.6"/>
      <inertia ixx="0.00189118" ixy="0.00030824" ixz="-0.00016306" iyy="0.00230913" iyz="0.00023375" izz="0.00179969"/>
    </inertial>
  </link>

  <joint name="lambda" type="continuous">
    <parent link="link2b"/>
    <child link="link3"/>
    <origin xyz="0.02 0.1 0.05" rpy="-0.8 0.35 2.4"/>
    <axis xyz="0.3 -1 0.5"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.12 0.04 -0.03" rpy="1.0 -0.7 0.3"/>
      <mass value="1.1"/>
      <inertia ixx="0.00508889" ixy="0.00055841" ixz="0.00083748" iyy="0.00656876" iyz="-0.00083291" izz="0.00534235"/>
    </inertial>
  </link>

  <joint name="wrist-roll" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.25 0.01 -0.03" rpy="0.15 -1.5707963268 0.6"/>
    <axis xyz="1 0.2 -0.1"/>
    <limit lower="-3.0" upper="3.0" effort="0" velocity="5"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0.05 0.02 0.08" rpy="-0.2 0.4 0.9"/>
      <mass value="0.4"/>
      <inertia ixx="0.00139766" ixy="-0.00014461" ixz="2.268e-05" iyy="0.00123675" iyz="-0.00014452" izz="0.00096558"/>
    </inertial>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link4"/>
    <child link="tool"/>
    <origin xyz="0.1 0 0.05" rpy="0.3 0.2 0.1"/>
  </joint>
  <link name="tool">
    <inertial>
      <origin xyz="0.02 -0.01 0.04" rpy="0.5 0.5 0.5"/>
      <mass value="0.3"/>
      <inertia ixx="0.00055452" ixy="5.168e-05" ixz="-2.771e-05" iyy="0.0004402" iyz="-5.721e-05" izz="0.00050528"/>
    </inertial>
  </link>
  <joint name="tcp_joint" type="fixed">
    <parent link="tool"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>
</robot>
