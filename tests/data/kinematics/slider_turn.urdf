<?xml version="1.0"?>
<!-- a slide along z (prismatic, 0..0.5 m) 0.05 m above the base, a continuous
     turn about z, and a fixed tool 0.1 m along x -->
<robot name="slider_turn">
  <link name="base"/><link name="carriage"/><link name="rotor"/><link name="tool"/>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="carriage"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="turn" type="continuous"><parent link="carriage"/><child link="rotor"/>
    <axis xyz="0 0 1"/></joint>
  <joint name="tool_mount" type="fixed"><parent link="rotor"/><child link="tool"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/></joint>
</robot>
