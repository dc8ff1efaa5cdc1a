<?xml version="1.0"?>
<!-- Nominal UR5 for igps: the model the controller, IK and planner know.
     Kinematics: the official UR5 DH parameters (d1=0.089159, a2=-0.425, a3=-0.39225, d4=0.10915,
     d5=0.09465, d6=0.0823) in the joint-origin form of ROS 2 ur_description, so that
     T(base_link -> tool0) = Rz(pi) * DH_FK(q) and T(base -> tool0) = DH_FK(q).
     Masses and centres of mass: Universal Robots' published UR5 values (as in ur_description).
     Inertias: solid cylinders of the collision primitives' size about each centre of mass (UR does
     not publish inertia tensors; ur_description's own values are cylinder approximations too).
     Limits: +-pi on every joint (thesis Table 4.1, MoveIt's joint-limited UR5); velocity 3.15 rad/s
     (base, shoulder, elbow) and 3.2 rad/s (wrists); effort 150 N m / 28 N m (UR5 joint sizes 3 and 1).
     Fixed frames carry an explicit zero-mass inertial: pybullet gives links without one 1 kg. -->
<robot name="ur5">
  <link name="base_link"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <link name="base_link_inertia">
    <inertial><origin xyz="0 0 0.03" rpy="0 0 0"/><mass value="4.0"/>
      <inertia ixx="0.00443333" ixy="0" ixz="0" iyy="0.00443333" iyz="0" izz="0.0072"/></inertial>
    <visual><origin xyz="0 0 0.04" rpy="0 0 0"/><geometry><cylinder radius="0.075" length="0.08"/></geometry></visual>
    <collision><origin xyz="0 0 0.04" rpy="0 0 0"/><geometry><cylinder radius="0.075" length="0.08"/></geometry></collision>
  </link>
  <link name="shoulder_link">
    <inertial><origin xyz="0 0.00193 -0.02561" rpy="0 0 0"/><mass value="3.7"/>
      <inertia ixx="0.0102675" ixy="0" ixz="0" iyy="0.0102675" iyz="0" izz="0.00666"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.15"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.15"/></geometry></collision>
  </link>
  <link name="upper_arm_link">
    <inertial><origin xyz="-0.2125 0 0.11336" rpy="0 0 0"/><mass value="8.393"/>
      <inertia ixx="0.0151074" ixy="0" ixz="0" iyy="0.13388584" iyz="0" izz="0.13388584"/></inertial>
    <visual><origin xyz="-0.2125 0 0.136" rpy="0 1.5707963267949 0"/><geometry><cylinder radius="0.06" length="0.425"/></geometry></visual>
    <collision><origin xyz="-0.2125 0 0.136" rpy="0 1.5707963267949 0"/><geometry><cylinder radius="0.06" length="0.425"/></geometry></collision>
  </link>
  <link name="forearm_link">
    <inertial><origin xyz="-0.196125 0 0.0165" rpy="0 0 0"/><mass value="2.275"/>
      <inertia ixx="0.00284375" ixy="0" ixz="0" iyy="0.030591179" iyz="0" izz="0.030591179"/></inertial>
    <visual><origin xyz="-0.196125 0 0.0165" rpy="0 1.5707963267949 0"/><geometry><cylinder radius="0.05" length="0.39225"/></geometry></visual>
    <collision><origin xyz="-0.196125 0 0.0165" rpy="0 1.5707963267949 0"/><geometry><cylinder radius="0.05" length="0.39225"/></geometry></collision>
  </link>
  <link name="wrist_1_link">
    <inertial><origin xyz="0 -0.0018 0.01634" rpy="0 0 0"/><mass value="1.219"/>
      <inertia ixx="0.0020799188" ixy="0" ixz="0" iyy="0.0020799188" iyz="0" izz="0.0012342375"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></collision>
  </link>
  <link name="wrist_2_link">
    <inertial><origin xyz="0 0.0018 0.01634" rpy="0 0 0"/><mass value="1.219"/>
      <inertia ixx="0.0020799188" ixy="0" ixz="0" iyy="0.0020799188" iyz="0" izz="0.0012342375"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></collision>
  </link>
  <link name="wrist_3_link">
    <inertial><origin xyz="0 0 -0.001159" rpy="0 0 0"/><mass value="0.1879"/>
      <inertia ixx="8.4695925e-05" ixy="0" ixz="0" iyy="8.4695925e-05" iyz="0" izz="0.00013211719"/></inertial>
    <visual><origin xyz="0 0 -0.01725" rpy="0 0 0"/><geometry><cylinder radius="0.0375" length="0.0345"/></geometry></visual>
    <collision><origin xyz="0 0 -0.01725" rpy="0 0 0"/><geometry><cylinder radius="0.0375" length="0.0345"/></geometry></collision>
  </link>
  <link name="flange"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <link name="tool0"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <link name="base"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <joint name="base_link-base_link_inertia" type="fixed"><parent link="base_link"/><child link="base_link_inertia"/><origin xyz="0 0 0" rpy="0 0 3.14159265358979"/></joint>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link_inertia"/><child link="shoulder_link"/><origin xyz="0 0 0.089159" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="150" velocity="3.15"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/><origin xyz="0 0 0" rpy="1.5707963267949 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="150" velocity="3.15"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/><origin xyz="-0.425 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="150" velocity="3.15"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/><origin xyz="-0.39225 0 0.10915" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="28" velocity="3.2"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/><origin xyz="0 -0.09465 0" rpy="1.5707963267949 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="28" velocity="3.2"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/><origin xyz="0 0.0823 0" rpy="1.5707963267949 3.14159265358979 3.14159265358979"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="28" velocity="3.2"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="wrist_3-flange" type="fixed"><parent link="wrist_3_link"/><child link="flange"/><origin xyz="0 0 0" rpy="0 -1.5707963267949 -1.5707963267949"/></joint>
  <joint name="flange-tool0" type="fixed"><parent link="flange"/><child link="tool0"/><origin xyz="0 0 0" rpy="1.5707963267949 0 1.5707963267949"/></joint>
  <joint name="base_link-base_fixed_joint" type="fixed"><parent link="base_link"/><child link="base"/><origin xyz="0 0 0" rpy="0 0 3.14159265358979"/></joint>
</robot>
