<?xml version="1.0"?>
<!-- Not well-formed: the <link> element of link1 is never closed (a truncated file). -->
<robot name="malformed">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
  </joint>
  <link name="link1">
    <inertial>
      <mass value="1.0"/>
