<?xml version="1.0"?>
<!-- hecatonquiros_6dof: the hecatonquiros arm of ../shared/ARMS.md (OpenRAVE offset chain),
     transcribed one body per link: origin xyz = the body translation in its
     parent frame, origin rpy = the listed fixed-axis rotations (roll about x,
     then pitch about y, then yaw about z), axis = the joint axis in the child
     frame. Metres and radians. Base link = "top" (the manipulator base). -->
<robot name="hecatonquiros_6dof">
  <link name="top"/>
  <link name="bottom"/>
  <link name="link1"/>
  <link name="link2"/>
  <link name="effector_connector"/>
  <link name="wrist1"/>
  <link name="wrist2"/>
  <link name="wrist3"/>
  <link name="tool_point"/>
  <joint name="J0" type="revolute">
    <parent link="top"/><child link="bottom"/>
    <origin xyz="0.0 0.0 0.03" rpy="0.0 0.0 0.0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.9198621771937625" upper="1.9198621771937625" effort="1.0" velocity="1.0"/>
  </joint>
  <joint name="J1" type="revolute">
    <parent link="bottom"/><child link="link1"/>
    <origin xyz="0.0 0.0 0.03" rpy="-1.5707963267948966 -1.5707963267948966 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.9198621771937625" upper="1.9198621771937625" effort="1.0" velocity="1.0"/>
  </joint>
  <joint name="J2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.148 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.9198621771937625" upper="1.9198621771937625" effort="1.0" velocity="1.0"/>
  </joint>
  <joint name="J3" type="revolute">
    <parent link="link2"/><child link="effector_connector"/>
    <origin xyz="0.06 0.0 0.0" rpy="0.0 1.5707963267948966 0.0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.9198621771937625" upper="1.9198621771937625" effort="1.0" velocity="1.0"/>
  </joint>
  <joint name="effector_connector_to_wrist1" type="fixed">
    <parent link="effector_connector"/><child link="wrist1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="J4" type="revolute">
    <parent link="wrist1"/><child link="wrist2"/>
    <origin xyz="0.0 0.0 0.115" rpy="0.0 -1.5707963267948966 0.0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7453292519943295" upper="1.7453292519943295" effort="1.0" velocity="1.0"/>
  </joint>
  <joint name="J5" type="revolute">
    <parent link="wrist2"/><child link="wrist3"/>
    <origin xyz="0.04 0.0 0.0" rpy="0.0 1.5707963267948966 0.0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.7453292519943295" upper="1.7453292519943295" effort="1.0" velocity="1.0"/>
  </joint>
  <joint name="wrist3_to_tool_point" type="fixed">
    <parent link="wrist3"/><child link="tool_point"/>
    <origin xyz="-0.015 0.0 0.15" rpy="0.0 0.0 0.0"/>
  </joint>
</robot>
