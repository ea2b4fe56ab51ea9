<?xml version="1.0"?>
<!-- Kinova Gen3 7-DoF, primitive geometry, generated from the published kinematics
     (Kinova ros_kortex gen3.xacro joint origins). Every joint axis is local z. -->
<robot name="kinova_gen3">
  <link name="base_link">
    <inertial><origin xyz="0 0 0.078215" rpy="0 0 0"/><mass value="1.697"/><inertia ixx="0.004521" ixy="0" ixz="0" iyy="0.004521" iyz="0" izz="0.002121"/></inertial>
    <visual><origin xyz="0 0 0.078215" rpy="-0 0 0"/><geometry><cylinder radius="0.05" length="0.156430"/></geometry></visual>
    <collision><origin xyz="0 0 0.078215" rpy="-0 0 0"/><geometry><cylinder radius="0.05" length="0.156430"/></geometry></collision>
  </link>
  <link name="shoulder_link">
    <inertial><origin xyz="0 0.0026875 -0.06419" rpy="0 0 0"/><mass value="1.3773"/><inertia ixx="0.002592" ixy="0" ixz="0" iyy="0.002592" iyz="0" izz="0.001395"/></inertial>
    <visual><origin xyz="0 0.0026875 -0.06419" rpy="-0.0418434542 3.14159265 0"/><geometry><cylinder radius="0.045" length="0.128492"/></geometry></visual>
    <collision><origin xyz="0 0.0026875 -0.06419" rpy="-0.0418434542 3.14159265 0"/><geometry><cylinder radius="0.045" length="0.128492"/></geometry></collision>
  </link>
  <link name="half_arm_1_link">
    <inertial><origin xyz="0 -0.10519 -0.0031875" rpy="0 0 0"/><mass value="1.1636"/><inertia ixx="0.004885" ixy="0" ixz="0" iyy="0.004885" iyz="0" izz="0.001178"/></inertial>
    <visual><origin xyz="0 -0.10519 -0.0031875" rpy="1.54050329 3.14159265 0"/><geometry><cylinder radius="0.045" length="0.210477"/></geometry></visual>
    <collision><origin xyz="0 -0.10519 -0.0031875" rpy="1.54050329 3.14159265 0"/><geometry><cylinder radius="0.045" length="0.210477"/></geometry></collision>
  </link>
  <link name="half_arm_2_link">
    <inertial><origin xyz="0 0.0031875 -0.10519" rpy="0 0 0"/><mass value="1.1636"/><inertia ixx="0.004885" ixy="0" ixz="0" iyy="0.004885" iyz="0" izz="0.001178"/></inertial>
    <visual><origin xyz="0 0.0031875 -0.10519" rpy="-0.0302930404 3.14159265 0"/><geometry><cylinder radius="0.045" length="0.210477"/></geometry></visual>
    <collision><origin xyz="0 0.0031875 -0.10519" rpy="-0.0302930404 3.14159265 0"/><geometry><cylinder radius="0.045" length="0.210477"/></geometry></collision>
  </link>
  <link name="forearm_link">
    <inertial><origin xyz="0 -0.104215 -0.0031875" rpy="0 0 0"/><mass value="0.9302"/><inertia ixx="0.003743" ixy="0" ixz="0" iyy="0.003743" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 -0.104215 -0.0031875" rpy="1.54022005 3.14159265 0"/><geometry><cylinder radius="0.04" length="0.208527"/></geometry></visual>
    <collision><origin xyz="0 -0.104215 -0.0031875" rpy="1.54022005 3.14159265 0"/><geometry><cylinder radius="0.04" length="0.208527"/></geometry></collision>
  </link>
  <link name="spherical_wrist_1_link">
    <inertial><origin xyz="0 8.7525e-05 -0.052965" rpy="0 0 0"/><mass value="0.6781"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 8.7525e-05 -0.052965" rpy="-0.00165250487 3.14159265 0"/><geometry><cylinder radius="0.035" length="0.105930"/></geometry></visual>
    <collision><origin xyz="0 8.7525e-05 -0.052965" rpy="-0.00165250487 3.14159265 0"/><geometry><cylinder radius="0.035" length="0.105930"/></geometry></collision>
  </link>
  <link name="spherical_wrist_2_link">
    <inertial><origin xyz="0 -0.052965 -8.7525e-05" rpy="0 0 0"/><mass value="0.6781"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 -0.052965 -8.7525e-05" rpy="1.56914382 3.14159265 0"/><geometry><cylinder radius="0.035" length="0.105930"/></geometry></visual>
    <collision><origin xyz="0 -0.052965 -8.7525e-05" rpy="1.56914382 3.14159265 0"/><geometry><cylinder radius="0.035" length="0.105930"/></geometry></collision>
  </link>
  <link name="bracelet_link">
    <inertial><origin xyz="0 0 -0.0307625" rpy="0 0 0"/><mass value="0.364"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 -0.0307625" rpy="-0 3.14159265 0"/><geometry><cylinder radius="0.035" length="0.061525"/></geometry></visual>
    <collision><origin xyz="0 0 -0.0307625" rpy="-0 3.14159265 0"/><geometry><cylinder radius="0.035" length="0.061525"/></geometry></collision>
  </link>
  <link name="end_effector_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.01"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  </link>
  <!-- The pusher: a 0.12 m rod of radius 0.01 m along the tool z axis; its tip (0, 0, 0.12) is the push point. -->
  <link name="pusher_link">
    <inertial><origin xyz="0 0 0.06" rpy="0 0 0"/><mass value="0.05"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-5"/></inertial>
    <visual><origin xyz="0 0 0.06" rpy="0 0 0"/><geometry><cylinder radius="0.01" length="0.12"/></geometry></visual>
    <collision><origin xyz="0 0 0.06" rpy="0 0 0"/><geometry><cylinder radius="0.01" length="0.12"/></geometry></collision>
  </link>
  <joint name="joint_1" type="continuous">
    <parent link="base_link"/><child link="shoulder_link"/>
    <origin xyz="0 0 0.15643" rpy="3.14159265 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="39" velocity="1.3963"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="shoulder_link"/><child link="half_arm_1_link"/>
    <origin xyz="0 0.005375 -0.12838" rpy="1.57079633 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.24" upper="2.24" effort="39" velocity="1.3963"/>
  </joint>
  <joint name="joint_3" type="continuous">
    <parent link="half_arm_1_link"/><child link="half_arm_2_link"/>
    <origin xyz="0 -0.21038 -0.006375" rpy="-1.57079633 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="39" velocity="1.3963"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="half_arm_2_link"/><child link="forearm_link"/>
    <origin xyz="0 0.006375 -0.21038" rpy="1.57079633 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.57" upper="2.57" effort="39" velocity="1.3963"/>
  </joint>
  <joint name="joint_5" type="continuous">
    <parent link="forearm_link"/><child link="spherical_wrist_1_link"/>
    <origin xyz="0 -0.20843 -0.006375" rpy="-1.57079633 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="9" velocity="1.2218"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="spherical_wrist_1_link"/><child link="spherical_wrist_2_link"/>
    <origin xyz="0 0.00017505 -0.10593" rpy="1.57079633 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.09" upper="2.09" effort="9" velocity="1.2218"/>
  </joint>
  <joint name="joint_7" type="continuous">
    <parent link="spherical_wrist_2_link"/><child link="bracelet_link"/>
    <origin xyz="0 -0.10593 -0.00017505" rpy="-1.57079633 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="9" velocity="1.2218"/>
  </joint>
  <joint name="end_effector" type="fixed">
    <parent link="bracelet_link"/><child link="end_effector_link"/>
    <origin xyz="0 0 -0.061525" rpy="3.14159265 0 0"/>
  </joint>
  <joint name="pusher_joint" type="fixed">
    <parent link="end_effector_link"/><child link="pusher_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
