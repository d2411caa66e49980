<!--
  One ViperX-300S-class gripper arm (SPEC §2); {{SIDE}} is "left" or "right".
  Link offsets, inertias and meshes follow the ViperX-300S model shipped in the gym-aloha wheel
  (Apache-2.0, meshes by Trossen Robotics); the gripper is re-parameterised to the SPEC finger
  range. Body frame: x forward (toward the table centre), z up.
-->
<body name="{{SIDE}}/base_link" pos="{{POS}}" quat="{{QUAT}}" childclass="robot" gravcomp="1">
  <geom class="visual" quat="0.707107 0 0 0.707107" type="mesh" mesh="vx300s_1_base"/>
  <body name="{{SIDE}}/shoulder_link" pos="0 0 0.079" gravcomp="1">
    <inertial pos="0.000259233 -3.3552e-06 0.0116129" quat="-0.476119 0.476083 0.52279 0.522826" mass="0.798614" diaginertia="0.00120156 0.00113744 0.0009388"/>
    <joint name="{{SIDE}}/waist" class="waist"/>
    <geom class="visual" pos="0 0 -0.003" quat="0.707107 0 0 0.707107" type="mesh" mesh="vx300s_2_shoulder"/>
    <body name="{{SIDE}}/upper_arm_link" pos="0 0 0.04805" gravcomp="1">
      <inertial pos="0.0206949 4e-10 0.226459" quat="0 0.0728458 0 0.997343" mass="0.792592" diaginertia="0.00911338 0.008925 0.000759317"/>
      <joint name="{{SIDE}}/shoulder" class="shoulder"/>
      <geom class="visual" quat="0.707107 0 0 0.707107" type="mesh" mesh="vx300s_3_upper_arm"/>
      <body name="{{SIDE}}/upper_forearm_link" pos="0.05955 0 0.3" gravcomp="1">
        <inertial pos="0.105723 0 0" quat="-0.000621631 0.704724 0.0105292 0.709403" mass="0.322228" diaginertia="0.00144107 0.00134228 0.000152047"/>
        <joint name="{{SIDE}}/elbow" class="elbow"/>
        <geom class="visual" type="mesh" mesh="vx300s_4_upper_forearm"/>
        <body name="{{SIDE}}/lower_forearm_link" pos="0.2 0 0" gravcomp="1">
          <inertial pos="0.0513477 0.00680462 0" quat="-0.702604 -0.0796724 -0.702604 0.0796724" mass="0.414823" diaginertia="0.0005911 0.000546493 0.000155707"/>
          <joint name="{{SIDE}}/forearm_roll" class="forearm_roll"/>
          <geom class="visual" quat="0 1 0 0" type="mesh" mesh="vx300s_5_lower_forearm"/>
          <body name="{{SIDE}}/wrist_link" pos="0.1 0 0" gravcomp="1">
            <inertial pos="0.046743 -7.6652e-06 0.010565" quat="-0.00100191 0.544586 0.0026583 0.8387" mass="0.115395" diaginertia="5.45707e-05 4.63101e-05 4.32692e-05"/>
            <joint name="{{SIDE}}/wrist_angle" class="wrist_angle"/>
            <geom class="visual" quat="0.707107 0 0 0.707107" type="mesh" mesh="vx300s_6_wrist"/>
            <body name="{{SIDE}}/gripper_link" pos="0.069744 0 0" gravcomp="1">
              <inertial pos="0.0395662 -2.56311e-07 0.00400649" quat="0.62033 0.619916 -0.339682 0.339869" mass="0.251652" diaginertia="0.000689546 0.000650316 0.000468142"/>
              <joint name="{{SIDE}}/wrist_rotate" class="wrist_rotate"/>
              <geom name="{{SIDE}}/gripper" pos="-0.02 0 0" quat="0.707107 0 0 0.707107" type="mesh" mesh="vx300s_7_gripper"/>
              <geom class="visual" pos="-0.020175 0 0" quat="0.707107 0 0 0.707107" type="mesh" mesh="vx300s_9_gripper_bar"/>
              <geom class="visual" pos="-0.0205 0 0" quat="0.707107 0 0 0.707107" type="mesh" mesh="vx300s_8_gripper_prop"/>
              <!-- Wrist camera (SPEC §2, fovy 58°): above the gripper, looking along the fingers. -->
              <camera name="wrist_cam_{{SIDE}}" pos="0.05 0 0.07" xyaxes="0 -1 0 0.574 0 0.819" fovy="58"/>
              <!-- Tool centre point between the finger pads: IK target and grasp reference. -->
              <site name="{{SIDE}}/tcp" pos="0.135 0 0" size="0.004" rgba="1 0 0 0" group="3"/>
              <body name="{{SIDE}}/left_finger_link" pos="0.0687 0 0" gravcomp="1">
                <inertial pos="0.017344 -0.0060692 0" quat="0.449364 0.449364 -0.54596 -0.54596" mass="0.034796" diaginertia="2.48003e-05 1.417e-05 1.20797e-05"/>
                <joint name="{{SIDE}}/left_finger" class="finger" axis="0 1 0"/>
                <geom name="{{SIDE}}/left_finger" pos="0.005 -0.033 0" euler="3.14 1.57 0" type="mesh" mesh="vx300s_10_finger_left"/>
                <geom class="pad" pos="0.0563 -0.0034 0.004"/>
                <geom class="pad" pos="0.0563 -0.0034 -0.004"/>
                <geom class="pad" pos="0.0713 -0.0034 0.003"/>
                <geom class="pad" pos="0.0713 -0.0034 -0.003"/>
              </body>
              <body name="{{SIDE}}/right_finger_link" pos="0.0687 0 0" gravcomp="1">
                <inertial pos="0.017344 0.0060692 0" quat="0.44937 -0.44937 0.545955 -0.545955" mass="0.034796" diaginertia="2.48002e-05 1.417e-05 1.20798e-05"/>
                <joint name="{{SIDE}}/right_finger" class="finger" axis="0 -1 0"/>
                <geom name="{{SIDE}}/right_finger" pos="0.005 0.033 0" euler="3.14 1.57 0" type="mesh" mesh="vx300s_10_finger_right"/>
                <geom class="pad" pos="0.0563 0.0034 0.004"/>
                <geom class="pad" pos="0.0563 0.0034 -0.004"/>
                <geom class="pad" pos="0.0713 0.0034 0.003"/>
                <geom class="pad" pos="0.0713 0.0034 -0.003"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </body>
</body>
