<!--
  The 7-DoF camera arm (SPEC §2) carrying a ZED-Mini-class stereo camera: four ViperX-like joints
  (waist, shoulder, elbow, forearm roll; same link offsets and meshes as the gripper arms), then a
  3-DoF wrist of our own (pitch, yaw, roll) built from primitives.
  Stereo pair: 6 cm baseline, fovy 95°. Camera frames: image x right, image y up, looking along -z;
  the "zed" body's x axis is the viewing direction.
-->
<body name="camera/base_link" pos="0 -0.513 0.02" quat="0.707107 0 0 0.707107" childclass="robot" gravcomp="1">
  <geom class="visual" quat="0.707107 0 0 0.707107" type="mesh" mesh="vx300s_1_base"/>
  <body name="camera/shoulder_link" pos="0 0 0.079" gravcomp="1">
    <inertial pos="0.000259233 -3.3552e-06 0.0116129" quat="-0.476119 0.476083 0.52279 0.522826" mass="0.798614" diaginertia="0.00120156 0.00113744 0.0009388"/>
    <joint name="camera/waist" class="waist"/>
    <geom class="visual" pos="0 0 -0.003" quat="0.707107 0 0 0.707107" type="mesh" mesh="vx300s_2_shoulder"/>
    <body name="camera/upper_arm_link" pos="0 0 0.04805" gravcomp="1">
      <inertial pos="0.0206949 4e-10 0.226459" quat="0 0.0728458 0 0.997343" mass="0.792592" diaginertia="0.00911338 0.008925 0.000759317"/>
      <joint name="camera/shoulder" class="shoulder"/>
      <geom class="visual" quat="0.707107 0 0 0.707107" type="mesh" mesh="vx300s_3_upper_arm"/>
      <body name="camera/upper_forearm_link" pos="0.05955 0 0.3" gravcomp="1">
        <inertial pos="0.105723 0 0" quat="-0.000621631 0.704724 0.0105292 0.709403" mass="0.322228" diaginertia="0.00144107 0.00134228 0.000152047"/>
        <joint name="camera/elbow" class="elbow"/>
        <geom class="visual" type="mesh" mesh="vx300s_4_upper_forearm"/>
        <body name="camera/lower_forearm_link" pos="0.2 0 0" gravcomp="1">
          <inertial pos="0.0513477 0.00680462 0" quat="-0.702604 -0.0796724 -0.702604 0.0796724" mass="0.414823" diaginertia="0.0005911 0.000546493 0.000155707"/>
          <joint name="camera/forearm_roll" class="forearm_roll"/>
          <geom class="visual" quat="0 1 0 0" type="mesh" mesh="vx300s_5_lower_forearm"/>
          <body name="camera/wrist_pitch_link" pos="0.1 0 0" gravcomp="1">
            <inertial pos="0.02 0 0" mass="0.08" diaginertia="3e-05 3e-05 2e-05"/>
            <joint name="camera/wrist_pitch" class="cam_wrist_pitch"/>
            <geom class="visual" type="capsule" fromto="0 -0.018 0 0 0.018 0" size="0.016" rgba="0.15 0.15 0.16 1"/>
            <geom class="visual" type="capsule" fromto="0 0 0 0.035 0 0" size="0.012" rgba="0.15 0.15 0.16 1"/>
            <body name="camera/wrist_yaw_link" pos="0.045 0 0" gravcomp="1">
              <inertial pos="0.015 0 0" mass="0.06" diaginertia="2e-05 2e-05 1e-05"/>
              <joint name="camera/wrist_yaw" class="cam_wrist_yaw"/>
              <geom class="visual" type="cylinder" fromto="0 0 -0.016 0 0 0.016" size="0.014" rgba="0.2 0.2 0.21 1"/>
              <geom class="visual" type="capsule" fromto="0 0 0 0.03 0 0" size="0.011" rgba="0.2 0.2 0.21 1"/>
              <body name="camera/wrist_roll_link" pos="0.04 0 0" gravcomp="1">
                <inertial pos="0.02 0 0" mass="0.09" diaginertia="3e-05 2e-05 2e-05"/>
                <joint name="camera/wrist_roll" class="cam_wrist_roll"/>
                <geom class="visual" type="cylinder" fromto="0 0 0 0.012 0 0" size="0.016" rgba="0.15 0.15 0.16 1"/>
                <!-- ZED Mini: 124 x 30 x 27 mm; its x axis is the optical axis. -->
                <!-- Mounted pitched 0.55 rad down so that the start pose looks at the workspace centre. -->
                <body name="camera/zed" pos="0.03 0 0" euler="0 0.55 0">
                  <geom name="camera/zed" type="box" size="0.0135 0.062 0.015" rgba="0.08 0.08 0.09 1" contype="0" conaffinity="0" mass="0.063"/>
                  <geom class="visual" type="cylinder" pos="0.0136 0.03 0" euler="0 1.5708 0" size="0.007 0.001" rgba="0.02 0.02 0.03 1"/>
                  <geom class="visual" type="cylinder" pos="0.0136 -0.03 0" euler="0 1.5708 0" size="0.007 0.001" rgba="0.02 0.02 0.03 1"/>
                  <camera name="zed_cam_left" pos="0.014 0.03 0" xyaxes="0 -1 0 0 0 1" fovy="95"/>
                  <camera name="zed_cam_right" pos="0.014 -0.03 0" xyaxes="0 -1 0 0 0 1" fovy="95"/>
                  <site name="camera/optical_center" pos="0.014 0 0" size="0.004" rgba="0 0 1 0" group="3"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </body>
</body>
