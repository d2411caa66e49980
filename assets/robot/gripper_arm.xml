<!--
  One ViperX-300S gripper arm of AV-ALOHA; {{SIDE}} is "left" or "right" (names as the original's:
  `left_waist`, `left_gripper_base`, `left_left_finger`, ...). Kinematics, inertials, joint classes
  and collision layout follow docs/av-aloha.md §2 (docs/sim.md has the table).
  Link frames: x forward (toward the table centre), z up at the start pose.

  Meshes: the ViperX-300S links are the gym-aloha wheel's (Apache-2.0, Trossen Robotics). The
  original's gripper is the ALOHA-2 one, whose meshes the wheel does not carry; the wheel's ALOHA-1
  gripper body, bar and fingers stand in for them, placed so that each finger's inner pad lies on
  the original's three fingertip spheres (docs/av-aloha.md §2.3), which are modelled exactly. The
  wrist camera's D405 body is a box of its size.
-->
<body name="{{SIDE}}_base_link" pos="{{POS}}" quat="{{QUAT}}" childclass="vx300s">
  <inertial pos="-0.0534774 -0.000562575 0.0205961" quat="-0.00292324 0.712517 0.00480387 0.701633" mass="0.969034" diaginertia="0.0071633 0.00602451 0.00169819"/>
  <geom class="visual" quat="1 0 0 1" mesh="vx300s_1_base"/>
  <geom class="collision" quat="1 0 0 1" mesh="vx300s_1_base"/>
  <body name="{{SIDE}}_shoulder_link" pos="0 0 0.079">
    <inertial pos="0.000259233 -3.3552e-06 0.0116129" quat="-0.476119 0.476083 0.52279 0.522826" mass="0.798614" diaginertia="0.00120156 0.00113744 0.0009388"/>
    <joint name="{{SIDE}}_waist" class="waist"/>
    <geom class="visual" pos="0 0 -0.003" quat="1 0 0 1" mesh="vx300s_2_shoulder"/>
    <geom class="collision" pos="0 0 -0.003" quat="1 0 0 1" mesh="vx300s_2_shoulder"/>
    <body name="{{SIDE}}_upper_arm_link" pos="0 0 0.04805">
      <inertial pos="0.0206949 4e-10 0.226459" quat="0 0.0728458 0 0.997343" mass="0.792592" diaginertia="0.00911338 0.008925 0.000759317"/>
      <joint name="{{SIDE}}_shoulder" class="shoulder"/>
      <geom class="visual" quat="1 0 0 1" mesh="vx300s_3_upper_arm"/>
      <geom class="collision" quat="1 0 0 1" mesh="vx300s_3_upper_arm"/>
      <body name="{{SIDE}}_upper_forearm_link" pos="0.05955 0 0.3">
        <inertial pos="0.105723 0 0" quat="-0.000621631 0.704724 0.0105292 0.709403" mass="0.322228" diaginertia="0.00144107 0.00134228 0.000152047"/>
        <joint name="{{SIDE}}_elbow" class="elbow"/>
        <geom class="visual" mesh="vx300s_4_upper_forearm"/>
        <geom class="collision" mesh="vx300s_4_upper_forearm"/>
        <body name="{{SIDE}}_lower_forearm_link" pos="0.2 0 0">
          <inertial pos="0.0513477 0.00680462 0" quat="-0.702604 -0.0796724 -0.702604 0.0796724" mass="0.414823" diaginertia="0.0005911 0.000546493 0.000155707"/>
          <joint name="{{SIDE}}_forearm_roll" class="forearm_roll"/>
          <geom class="visual" quat="0 1 0 0" mesh="vx300s_5_lower_forearm"/>
          <geom class="collision" quat="0 1 0 0" mesh="vx300s_5_lower_forearm"/>
          <body name="{{SIDE}}_wrist_link" pos="0.1 0 0">
            <inertial pos="0.046743 -7.6652e-06 0.010565" quat="-0.00100191 0.544586 0.0026583 0.8387" mass="0.115395" diaginertia="5.45707e-05 4.63101e-05 4.32692e-05"/>
            <joint name="{{SIDE}}_wrist_angle" class="wrist_angle"/>
            <geom class="visual" quat="1 0 0 1" mesh="vx300s_6_wrist"/>
            <geom class="collision" quat="1 0 0 1" mesh="vx300s_6_wrist"/>
            <body name="{{SIDE}}_gripper_link" pos="0.069744 0 0">
              <inertial pos="0.0395662 -2.56311e-07 0.00400649" quat="0.62033 0.619916 -0.339682 0.339869" mass="0.251652" diaginertia="0.000689546 0.000650316 0.000468142"/>
              <joint name="{{SIDE}}_wrist_rotate" class="wrist_rotate"/>
              <!-- Between the fingertips: the scripted expert's grasp point. -->
              <site name="{{SIDE}}_gripper" pos="0.13 0 -0.003" group="5"/>
              <!-- The end-effector site of the original's IK and of the dataset's arm poses. -->
              <site name="{{SIDE}}_gripper_control" euler="0 0 {{CONTROL_YAW}}" group="5"/>
              <body name="{{SIDE}}_gripper_base" pos="0.035 0 0" euler="0 1.57 -1.57">
                <inertial pos="0.000182154 -0.0341589 -0.0106026" quat="0.435286 0.557074 -0.551539 0.442718" mass="0.42158" diaginertia="0.00110438 0.000790537 0.000469727"/>
                <!-- ALOHA-1 gripper body, bar and prop where the gym-aloha arm has them on its gripper link. -->
                <geom class="visual" pos="0 -4.4e-05 -0.055" quat="0.000282 -0.000281 -0.706825 0.707388" mesh="vx300s_7_gripper"/>
                <geom class="collision" pos="0 -4.4e-05 -0.055" quat="0.000282 -0.000281 -0.706825 0.707388" mesh="vx300s_7_gripper"/>
                <geom class="visual" pos="0 -4.4e-05 -0.055175" quat="0.000282 -0.000281 -0.706825 0.707388" mesh="vx300s_9_gripper_bar"/>
                <geom class="collision" pos="0 -4.4e-05 -0.055175" quat="0.000282 -0.000281 -0.706825 0.707388" mesh="vx300s_9_gripper_bar"/>
                <geom class="visual" pos="0 -4.4e-05 -0.0555" quat="0.000282 -0.000281 -0.706825 0.707388" mesh="vx300s_8_gripper_prop"/>
                <!-- D405 wrist camera body (42 x 42 x 23 mm), just behind the camera's optical centre. -->
                <geom class="visual" type="box" size="0.021 0.021 0.0115" pos="0 -0.08776 -0.02093" euler="2.70525955359 0 0"/>
                <geom class="collision" type="box" size="0.021 0.021 0.0115" pos="0 -0.08776 -0.02093" euler="2.70525955359 0 0"/>
                <camera name="wrist_cam_{{SIDE}}" pos="0 -0.0824748 -0.0095955" mode="fixed" euler="2.70525955359 0 0" fovy="58"/>
                <body name="{{SIDE}}_left_finger_link" pos="0.0191 -0.0141637 0.0211727" quat="1 -1 -1 1">
                  <inertial pos="0.0143478 -0.0284791 0.0122897" quat="0.535486 0.458766 -0.450407 0.547651" mass="0.0862937" diaginertia="5.86848e-05 4.46887e-05 1.8397e-05"/>
                  <joint name="{{SIDE}}_left_finger" class="left_finger"/>
                  <geom class="visual" pos="0.017215 -0.005825 0.056998" quat="0.000282 0.001408 -0.707106 0.707106" mesh="vx300s_10_finger_right"/>
                  <geom name="{{SIDE}}_left_finger" class="collision" pos="0.017215 -0.005825 0.056998" quat="0.000282 0.001408 -0.707106 0.707106" mesh="vx300s_10_finger_right"/>
                  <geom name="{{SIDE}}_left_g0" class="sphere_collision" pos="0.013 -0.0892 0.0268"/>
                  <geom name="{{SIDE}}_left_g1" class="sphere_collision" pos="0.0222 -0.0892 0.0268"/>
                  <geom name="{{SIDE}}_left_g2" class="sphere_collision" pos="0.0182 -0.0845 0.0266"/>
                  <site name="{{SIDE}}_left_finger" pos="0.015 -0.06 0.02"/>
                </body>
                <body name="{{SIDE}}_right_finger_link" pos="-0.0191 -0.0141637 0.0211727" quat="1 1 1 1">
                  <inertial pos="0.0143711 0.0284792 0.0121421" quat="0.461317 0.537615 -0.545478 0.447894" mass="0.0862932" diaginertia="5.86828e-05 4.46887e-05 1.83949e-05"/>
                  <joint name="{{SIDE}}_right_finger" class="right_finger"/>
                  <geom class="visual" pos="0.017155 0.005825 0.057002" quat="0.001408 -0.000282 0.707106 0.707106" mesh="vx300s_10_finger_left"/>
                  <geom name="{{SIDE}}_right_finger" class="collision" pos="0.017155 0.005825 0.057002" quat="0.001408 -0.000282 0.707106 0.707106" mesh="vx300s_10_finger_left"/>
                  <geom name="{{SIDE}}_right_g0" class="sphere_collision" pos="0.013 0.0892 0.0268"/>
                  <geom name="{{SIDE}}_right_g1" class="sphere_collision" pos="0.0222 0.0892 0.0268"/>
                  <geom name="{{SIDE}}_right_g2" class="sphere_collision" pos="0.0182 0.0845 0.0266"/>
                  <site name="{{SIDE}}_right_finger" pos="0.015 0.06 0.02"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </body>
</body>
