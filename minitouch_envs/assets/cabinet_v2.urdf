<?xml version="1.0"?>
<!-- MiniTouch v2 cabinet: the reference MiniTouch's cabinet as measured in its world (boxes fitted to the convex
     parts of its collision mesh; its own mesh and URDF are not used), in world coordinates: load it at the origin
     with a fixed base. A 1 m wide carcass (x 0.695-1.047, y -0.502-0.502, z 0.016-0.883: back, sides, bottom, a
     shelf at z 0.44-0.47 and top), open at the front; its left door (0.05 x 0.493 x 0.838 m, y -0.497 to -0.004)
     turns on a vertical hinge at (0.712, -0.486) and opens towards the robot (positive angle); the right half has no
     door, as the reference's. The reference's door has no handle in its collision shape; this one has a vertical
     bar 4.8 cm in front of the door near its free edge, at the height of the hand's bounds (z 0.10-0.15). -->
<robot name="minitouch_cabinet_v2">
  <material name="carcass_gray"><color rgba="0.8 0.8 0.8 1"/></material>
  <material name="door_white"><color rgba="0.95 0.95 0.95 1"/></material>
  <material name="handle_dark"><color rgba="0.15 0.15 0.15 1"/></material>
  <link name="carcass">
    <inertial><origin xyz="0 0 0"/><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
    <visual><origin xyz="1.0275 0 0.4495"/><geometry><box size="0.039 1.004 0.867"/></geometry><material name="carcass_gray"/></visual>
    <collision><origin xyz="1.0275 0 0.4495"/><geometry><box size="0.039 1.004 0.867"/></geometry></collision>
    <visual><origin xyz="0.8645 -0.487 0.462"/><geometry><box size="0.287 0.03 0.842"/></geometry><material name="carcass_gray"/></visual>
    <collision><origin xyz="0.8645 -0.487 0.462"/><geometry><box size="0.287 0.03 0.842"/></geometry></collision>
    <visual><origin xyz="0.8645 0.487 0.462"/><geometry><box size="0.287 0.03 0.842"/></geometry><material name="carcass_gray"/></visual>
    <collision><origin xyz="0.8645 0.487 0.462"/><geometry><box size="0.287 0.03 0.842"/></geometry></collision>
    <visual><origin xyz="0.8515 0 0.0285"/><geometry><box size="0.313 1.004 0.025"/></geometry><material name="carcass_gray"/></visual>
    <collision><origin xyz="0.8515 0 0.0285"/><geometry><box size="0.313 1.004 0.025"/></geometry></collision>
    <visual><origin xyz="0.8795 0 0.451"/><geometry><box size="0.317 1.004 0.03"/></geometry><material name="carcass_gray"/></visual>
    <collision><origin xyz="0.8795 0 0.451"/><geometry><box size="0.317 1.004 0.03"/></geometry></collision>
    <visual><origin xyz="0.8665 0 0.868"/><geometry><box size="0.343 1.004 0.03"/></geometry><material name="carcass_gray"/></visual>
    <collision><origin xyz="0.8665 0 0.868"/><geometry><box size="0.343 1.004 0.03"/></geometry></collision>
  </link>
  <link name="door">
    <contact><lateral_friction value="1.0"/></contact>
    <inertial><origin xyz="-0.013 0.2355 0.01"/><mass value="2.64"/><inertia ixx="0.2" ixy="0" ixz="0" iyy="0.16" iyz="0" izz="0.06"/></inertial>
    <visual><origin xyz="-0.013 0.2355 0.01"/><geometry><box size="0.05 0.493 0.838"/></geometry><material name="door_white"/></visual>
    <collision><origin xyz="-0.013 0.2355 0.01"/><geometry><box size="0.05 0.493 0.838"/></geometry></collision>
    <visual><origin xyz="-0.078 0.44 -0.325"/><geometry><cylinder radius="0.008" length="0.14"/></geometry><material name="handle_dark"/></visual>
    <collision><origin xyz="-0.078 0.44 -0.325"/><geometry><cylinder radius="0.008" length="0.14"/></geometry></collision>
    <visual><origin xyz="-0.058 0.44 -0.27"/><geometry><box size="0.044 0.012 0.012"/></geometry><material name="handle_dark"/></visual>
    <collision><origin xyz="-0.058 0.44 -0.27"/><geometry><box size="0.044 0.012 0.012"/></geometry></collision>
    <visual><origin xyz="-0.058 0.44 -0.38"/><geometry><box size="0.044 0.012 0.012"/></geometry><material name="handle_dark"/></visual>
    <collision><origin xyz="-0.058 0.44 -0.38"/><geometry><box size="0.044 0.012 0.012"/></geometry></collision>
  </link>
  <joint name="door_hinge" type="revolute">
    <parent link="carcass"/>
    <child link="door"/>
    <origin xyz="0.712 -0.486 0.45"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.57" effort="1000" velocity="3"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
</robot>
