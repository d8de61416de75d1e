<?xml version="1.0"?>
<!--
  Franka Emika Panda arm with hand, written for masked-irl from Franka's published kinematics
  (modified DH, Craig convention; every revolute joint turns about its local z axis).
  Joint limits are Franka's published position limits. Collision geometry is a few capsules per
  link (no meshes); inertials are approximate except the hand's centre of mass, which sits 0.04 m
  along the hand frame's z axis: the end-effector point the state stores.
-->
<robot name="panda">
  <link name="panda_link0">
    <inertial><origin xyz="0 0 0.05"/><mass value="0.63"/><inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/></inertial>
    <collision name="base"><origin xyz="0 0 0.08"/><geometry><capsule radius="0.08" length="0.1"/></geometry></collision>
  </link>
  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/><child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link1">
    <inertial><origin xyz="0 0 -0.1"/><mass value="4.97"/><inertia ixx="0.0703" ixy="0" ixz="0" iyy="0.0706" iyz="0" izz="0.0091"/></inertial>
    <collision name="shoulder"><origin xyz="0 0 -0.095"/><geometry><capsule radius="0.06" length="0.19"/></geometry></collision>
  </link>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/><child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link2">
    <inertial><origin xyz="0 -0.1 0"/><mass value="0.646"/><inertia ixx="0.0079" ixy="0" ixz="0" iyy="0.0028" iyz="0" izz="0.0254"/></inertial>
    <collision name="upper_arm_low"><origin xyz="0 -0.1 0" rpy="1.5707963267948966 0 0"/><geometry><capsule radius="0.06" length="0.2"/></geometry></collision>
  </link>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/><child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link3">
    <inertial><origin xyz="0.04 0 -0.05"/><mass value="3.228"/><inertia ixx="0.0375" ixy="0" ixz="0" iyy="0.0362" iyz="0" izz="0.0108"/></inertial>
    <collision name="upper_arm_high"><origin xyz="0 0 -0.07"/><geometry><capsule radius="0.06" length="0.14"/></geometry></collision>
    <collision name="elbow_offset"><origin xyz="0.04 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.055" length="0.08"/></geometry></collision>
  </link>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/><child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link4">
    <inertial><origin xyz="-0.04 0.05 0"/><mass value="3.587"/><inertia ixx="0.0371" ixy="0" ixz="0" iyy="0.0362" iyz="0" izz="0.0108"/></inertial>
    <collision name="elbow"><origin xyz="0 0.05 0" rpy="1.5707963267948966 0 0"/><geometry><capsule radius="0.06" length="0.1"/></geometry></collision>
  </link>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/><child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link5">
    <inertial><origin xyz="0 0.04 -0.11"/><mass value="1.226"/><inertia ixx="0.0360" ixy="0" ixz="0" iyy="0.0367" iyz="0" izz="0.0047"/></inertial>
    <collision name="forearm"><origin xyz="0 0 -0.16"/><geometry><capsule radius="0.055" length="0.24"/></geometry></collision>
  </link>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/><child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link6">
    <inertial><origin xyz="0.05 0 0"/><mass value="1.666"/><inertia ixx="0.0019" ixy="0" ixz="0" iyy="0.0043" iyz="0" izz="0.0054"/></inertial>
    <collision name="wrist"><origin xyz="0.044 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.05" length="0.088"/></geometry></collision>
  </link>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/><child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link7">
    <inertial><origin xyz="0 0 0.05"/><mass value="0.735"/><inertia ixx="0.0125" ixy="0" ixz="0" iyy="0.0100" iyz="0" izz="0.0048"/></inertial>
    <collision name="flange_body"><origin xyz="0 0 0.04"/><geometry><capsule radius="0.05" length="0.08"/></geometry></collision>
  </link>
  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/><child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <link name="panda_link8">
    <inertial><origin xyz="0 0 0"/><mass value="0.01"/><inertia ixx="0.00001" ixy="0" ixz="0" iyy="0.00001" iyz="0" izz="0.00001"/></inertial>
  </link>
  <joint name="panda_hand_joint" type="fixed">
    <parent link="panda_link8"/><child link="panda_hand"/>
    <origin xyz="0 0 0" rpy="0 0 -0.7853981633974483"/>
  </joint>
  <link name="panda_hand">
    <inertial><origin xyz="0 0 0.04"/><mass value="0.73"/><inertia ixx="0.0025" ixy="0" ixz="0" iyy="0.0008" iyz="0" izz="0.0023"/></inertial>
    <collision name="gripper"><origin xyz="0 0 0.03" rpy="1.5707963267948966 0 0"/><geometry><capsule radius="0.03" length="0.16"/></geometry></collision>
    <collision name="fingers"><origin xyz="0 0 0.085"/><geometry><capsule radius="0.02" length="0.04"/></geometry></collision>
  </link>
</robot>
