<?xml version="1.0"?>
<!--
  Hydraulic Shoulder: a spherical parallel manipulator whose moving platform only rotates about
  the fixed centre C. Every number here comes from ../config/hydraulic_shoulder.yaml (the one
  place where the robot's numbers live); test/test_urdf.py in shoulder_kinematics checks that
  this file agrees with it.

  Convention: the base frame {A} (link shoulder_base) has its origin at C, z0 normal to the
  plane of the actuator base points, x0 along the bisector of angle A1-C-A4. The platform
  orientation is R = Rz(theta_z) Ry(theta_y) Rx(theta_x), rotations about the FIXED base axes,
  generalized coordinates theta = (theta_x, theta_y, theta_z) [rad]. The four actuators and the
  passive limb are not modelled as joints: the orientation is realised by the equivalent serial
  chain shoulder_base -theta_z-> theta_z_link -theta_y-> theta_y_link -theta_x-> platform,
  all three joint origins at C.

  Visualisation: a robot_state_publisher fed with the estimator's `platform_state`
  sensor_msgs/JointState (names theta_x, theta_y, theta_z, positions in rad) publishes the TF
  of the platform and so shows the estimated pose.
-->
<robot name="hydraulic_shoulder">

  <material name="base_grey">
    <color rgba="0.45 0.45 0.48 1.0"/>
  </material>
  <material name="joint_red">
    <color rgba="0.80 0.15 0.15 1.0"/>
  </material>
  <material name="limb_steel">
    <color rgba="0.70 0.72 0.75 1.0"/>
  </material>
  <material name="platform_blue">
    <color rgba="0.15 0.35 0.75 1.0"/>
  </material>

  <!-- Base {A}, origin at the rotation centre C. No inertial: it is the fixed root. -->
  <link name="shoulder_base">
    <!-- thin base plate in the z = 0 plane, reaching past the base points (l_b = 0.20 m) -->
    <visual name="base_plate">
      <origin xyz="0 0 -0.005" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.23" length="0.01"/>
      </geometry>
      <material name="base_grey"/>
    </visual>
    <!-- actuator base points a_i = (+-l_b sin(alpha), +-l_b cos(alpha), 0), l_b = 0.20 m,
         alpha = 30 deg (seed eq. 5) -->
    <visual name="base_point_a1">
      <origin xyz="0.1 -0.17320508075688773 0" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.015"/>
      </geometry>
      <material name="joint_red"/>
    </visual>
    <visual name="base_point_a2">
      <origin xyz="-0.1 -0.17320508075688773 0" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.015"/>
      </geometry>
      <material name="joint_red"/>
    </visual>
    <visual name="base_point_a3">
      <origin xyz="-0.1 0.17320508075688773 0" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.015"/>
      </geometry>
      <material name="joint_red"/>
    </visual>
    <visual name="base_point_a4">
      <origin xyz="0.1 0.17320508075688773 0" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.015"/>
      </geometry>
      <material name="joint_red"/>
    </visual>
    <!-- the fixed centre C -->
    <visual name="centre_c">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.02"/>
      </geometry>
      <material name="joint_red"/>
    </visual>
  </link>

  <!-- Massless intermediate links of the equivalent serial chain: no visual, a negligible but
       valid inertial (positive mass, positive definite inertia). -->
  <link name="theta_z_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1e-6"/>
      <inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/>
    </inertial>
  </link>

  <link name="theta_y_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1e-6"/>
      <inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/>
    </inertial>
  </link>

  <!-- Moving body: platform plus the arm it carries, rigid, rotating about C. Link frame = body
       frame, origin at C, body z along the passive limb CP. -->
  <link name="platform">
    <!-- body.mass = 4 kg, body.com_height = 0.30 m along body z from C,
         body.inertia_com = diag(0.05, 0.05, 0.02) kg m^2 about the COM, body axes -->
    <inertial>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.05" ixy="0.0" ixz="0.0" iyy="0.05" iyz="0.0" izz="0.02"/>
    </inertial>
    <!-- passive limb from C to the platform centre P, |CP| = 0.50 m along body z -->
    <visual name="passive_limb">
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.015" length="0.5"/>
      </geometry>
      <material name="limb_steel"/>
    </visual>
    <!-- platform bar at P, along body y through P1 and P2 -->
    <visual name="platform_bar">
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry>
        <box size="0.04 0.14 0.01"/>
      </geometry>
      <material name="platform_blue"/>
    </visual>
    <!-- moving attachment points, P + (0, -+l_d, -l_k), l_d = 0.05 m, l_k = 0.01 m
         (seed eq. 6): P1 carries actuators 1 and 2, P2 carries actuators 3 and 4 -->
    <visual name="attachment_p1">
      <origin xyz="0 -0.05 0.49" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.012"/>
      </geometry>
      <material name="joint_red"/>
    </visual>
    <visual name="attachment_p2">
      <origin xyz="0 0.05 0.49" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.012"/>
      </geometry>
      <material name="joint_red"/>
    </visual>
  </link>

  <!-- Joint limits mirror workspace.angle_limits in ../config/hydraulic_shoulder.yaml:
       [-30, 30] deg = [-pi/6, pi/6] rad for each of theta_x, theta_y, theta_z.
       effort [N m, generalized torque] and velocity [rad/s] are nominal values for tools
       that require them; the stack does not use them. -->
  <joint name="theta_z" type="revolute">
    <parent link="shoulder_base"/>
    <child link="theta_z_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.5235987755982988" upper="0.5235987755982988" effort="300.0" velocity="2.0"/>
  </joint>

  <joint name="theta_y" type="revolute">
    <parent link="theta_z_link"/>
    <child link="theta_y_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5235987755982988" upper="0.5235987755982988" effort="300.0" velocity="2.0"/>
  </joint>

  <joint name="theta_x" type="revolute">
    <parent link="theta_y_link"/>
    <child link="platform"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.5235987755982988" upper="0.5235987755982988" effort="300.0" velocity="2.0"/>
  </joint>

</robot>
