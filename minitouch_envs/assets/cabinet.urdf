<?xml version="1.0"?>
<!-- MiniTouch cabinet: a fixed carcass open at the front, a door on a vertical hinge and a bar handle.
     Frame: origin at the bottom of the front face, x pointing into the cabinet, z up.
     The door hinge is the carcass's front-left edge seen from the robot (y = -0.12); the door opens towards -x
     (positive joint angle) and the handle is 4 cm from the door's free edge. -->
<robot name="minitouch_cabinet">
  <material name="cabinet_gray"><color rgba="0.55 0.55 0.6 1"/></material>
  <material name="door_gray"><color rgba="0.75 0.75 0.8 1"/></material>
  <material name="handle_dark"><color rgba="0.1 0.1 0.1 1"/></material>
  <!-- The base inertial frame must sit at the link origin: PyBullet places a base by its inertial frame. -->
  <link name="carcass">
    <inertial><origin xyz="0 0 0"/><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
    <visual><origin xyz="0.19 0 0.13"/><geometry><box size="0.02 0.24 0.26"/></geometry><material name="cabinet_gray"/></visual>
    <collision><origin xyz="0.19 0 0.13"/><geometry><box size="0.02 0.24 0.26"/></geometry></collision>
    <visual><origin xyz="0.1 -0.11 0.13"/><geometry><box size="0.2 0.02 0.26"/></geometry><material name="cabinet_gray"/></visual>
    <collision><origin xyz="0.1 -0.11 0.13"/><geometry><box size="0.2 0.02 0.26"/></geometry></collision>
    <visual><origin xyz="0.1 0.11 0.13"/><geometry><box size="0.2 0.02 0.26"/></geometry><material name="cabinet_gray"/></visual>
    <collision><origin xyz="0.1 0.11 0.13"/><geometry><box size="0.2 0.02 0.26"/></geometry></collision>
    <visual><origin xyz="0.1 0 0.25"/><geometry><box size="0.2 0.24 0.02"/></geometry><material name="cabinet_gray"/></visual>
    <collision><origin xyz="0.1 0 0.25"/><geometry><box size="0.2 0.24 0.02"/></geometry></collision>
    <visual><origin xyz="0.1 0 0.01"/><geometry><box size="0.2 0.24 0.02"/></geometry><material name="cabinet_gray"/></visual>
    <collision><origin xyz="0.1 0 0.01"/><geometry><box size="0.2 0.24 0.02"/></geometry></collision>
  </link>
  <link name="door">
    <inertial><origin xyz="-0.01 0.12 0"/><mass value="1.0"/><inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/></inertial>
    <visual><origin xyz="-0.011 0.12 0"/><geometry><box size="0.02 0.24 0.25"/></geometry><material name="door_gray"/></visual>
    <collision><origin xyz="-0.011 0.12 0"/><geometry><box size="0.02 0.24 0.25"/></geometry></collision>
    <visual><origin xyz="-0.035 0.20 0.045"/><geometry><box size="0.03 0.012 0.012"/></geometry><material name="handle_dark"/></visual>
    <collision><origin xyz="-0.035 0.20 0.045"/><geometry><box size="0.03 0.012 0.012"/></geometry></collision>
    <visual><origin xyz="-0.035 0.20 -0.045"/><geometry><box size="0.03 0.012 0.012"/></geometry><material name="handle_dark"/></visual>
    <collision><origin xyz="-0.035 0.20 -0.045"/><geometry><box size="0.03 0.012 0.012"/></geometry></collision>
    <visual><origin xyz="-0.055 0.20 0"/><geometry><cylinder radius="0.008" length="0.11"/></geometry><material name="handle_dark"/></visual>
    <collision><origin xyz="-0.055 0.20 0"/><geometry><cylinder radius="0.008" length="0.11"/></geometry></collision>
  </link>
  <joint name="door_hinge" type="revolute">
    <parent link="carcass"/>
    <child link="door"/>
    <origin xyz="0 -0.12 0.13"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.6" effort="100" velocity="3"/>
    <dynamics damping="0.2" friction="0.0"/>
  </joint>
</robot>
