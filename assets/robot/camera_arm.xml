<!--
  The 7-DoF camera arm of AV-ALOHA ("middle", docs/av-aloha.md §3): the ViperX base, shoulder,
  upper arm and forearms, then wrist_1 (axis x), wrist_2 (axis (0, -1, 0)) and wrist_3 (axis
  (0, 0, -1)) carrying a ZED Mini. Names as the original's (`middle_waist`, ...,
  `middle_wrist_3_joint`, body `vx300s_7dof_wrist_3_link`, site `middle_zed_camera_center`).

  The gym-aloha wheel has no meshes of the 7-DoF wrist and the ZED: those links collide and render
  as primitives of their size. Where the original states no inertia (wrist_2, wrist_3) the links
  get the inertia of a solid of their mass and size (docs/sim.md).
  wrist_3 frame: the stereo pair looks along +y; the left camera sits at +x (image left).
-->
<body name="middle_base_link" pos="{{POS}}" quat="{{QUAT}}" childclass="vx300s">
  <inertial pos="-0.0534774 -0.000562575 0.0205961" quat="-0.00292324 0.712517 0.00480387 0.701633" mass="0.969034" diaginertia="0.0071633 0.00602451 0.00169819"/>
  <geom class="visual" quat="1 0 0 1" mesh="vx300s_1_base"/>
  <geom class="collision" quat="1 0 0 1" mesh="vx300s_1_base"/>
  <body name="middle_shoulder_link" pos="0 0 0.079">
    <inertial pos="0.000259233 -3.3552e-06 0.0116129" quat="-0.476119 0.476083 0.52279 0.522826" mass="0.798614" diaginertia="0.00120156 0.00113744 0.0009388"/>
    <joint name="middle_waist" class="waist"/>
    <geom class="visual" pos="0 0 -0.003" quat="1 0 0 1" mesh="vx300s_2_shoulder"/>
    <geom class="collision" pos="0 0 -0.003" quat="1 0 0 1" mesh="vx300s_2_shoulder"/>
    <body name="middle_upper_arm_link" pos="0 0 0.04805">
      <inertial pos="0.0206949 4e-10 0.226459" quat="0 0.0728458 0 0.997343" mass="0.792592" diaginertia="0.00911338 0.008925 0.000759317"/>
      <joint name="middle_shoulder" class="shoulder"/>
      <geom class="visual" quat="1 0 0 1" mesh="vx300s_3_upper_arm"/>
      <geom class="collision" quat="1 0 0 1" mesh="vx300s_3_upper_arm"/>
      <body name="middle_upper_forearm_link" pos="0.05955 0 0.3">
        <inertial pos="0.105723 0 0" quat="-0.000621631 0.704724 0.0105292 0.709403" mass="0.322228" diaginertia="0.00144107 0.00134228 0.000152047"/>
        <joint name="middle_elbow" class="elbow"/>
        <geom class="visual" mesh="vx300s_4_upper_forearm"/>
        <geom class="collision" mesh="vx300s_4_upper_forearm"/>
        <body name="middle_lower_forearm_link" pos="0.2 0 0">
          <inertial pos="0.0513477 0.00680462 0" quat="-0.702604 -0.0796724 -0.702604 0.0796724" mass="0.414823" diaginertia="0.0005911 0.000546493 0.000155707"/>
          <joint name="middle_forearm_roll" class="forearm_roll"/>
          <geom class="visual" quat="0 1 0 0" mesh="vx300s_5_lower_forearm"/>
          <geom class="collision" quat="0 1 0 0" mesh="vx300s_5_lower_forearm"/>
          <body name="middle_wrist_1_link" pos="0.1 0 0" quat="0.707107 0 0 0.707107">
            <!-- The original states mass and centre of mass; the inertia is the ViperX wrist link's. -->
            <inertial pos="-0.000160564 -0.0478364 0.0111147" mass="0.115395" diaginertia="5.45707e-05 4.63101e-05 4.32692e-05"/>
            <joint name="middle_wrist_1_joint" class="wrist_1_joint"/>
            <geom class="visual" type="capsule" fromto="0 0 0 0 -0.055 0" size="0.018"/>
            <geom class="collision" type="capsule" fromto="0 0 0 0 -0.055 0" size="0.018"/>
            <body name="middle_wrist_2_link" pos="-0.000161 -0.07 0">
              <inertial pos="0 -0.02 0.012" mass="0.1" diaginertia="2.5e-05 2.5e-05 1.5e-05"/>
              <joint name="middle_wrist_2_joint" class="wrist_2_joint"/>
              <geom class="visual" type="capsule" fromto="0 0 0 0 -0.03 0.02" size="0.016"/>
              <geom class="collision" type="capsule" fromto="0 0 0 0 -0.03 0.02" size="0.016"/>
              <body name="vx300s_7dof_wrist_3_link" pos="0 -0.04125 0.02475" quat="0 -1 0 0">
                <inertial pos="0 -0.008 -0.04" mass="0.219682" diaginertia="3e-05 0.0003 0.0003"/>
                <joint name="middle_wrist_3_joint" class="wrist_3_joint"/>
                <geom class="visual" type="cylinder" fromto="0 0 0 0 0 -0.028" size="0.017"/>
                <geom class="collision" type="cylinder" fromto="0 0 0 0 0 -0.028" size="0.017"/>
                <!-- ZED Mini, 124.5 x 26.5 x 30.5 mm; its front face just behind the cameras. -->
                <geom class="visual" type="box" pos="0 -0.0125 -0.04325" size="0.06225 0.01325 0.01525"/>
                <geom class="collision" type="box" pos="0 -0.0125 -0.04325" size="0.06225 0.01325 0.01525"/>
                <site name="middle_zed_camera_center" pos="0 0.00119254 -0.04325" quat="0 0.707107 0.707107 0"/>
                <camera name="zed_cam_left" pos="0.03 0.00119254 -0.04325" mode="fixed" euler="1.57079632679 0 3.14159265359" fovy="95"/>
                <camera name="zed_cam_right" pos="-0.03 0.00119254 -0.04325" mode="fixed" euler="1.57079632679 0 3.14159265359" fovy="95"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </body>
</body>
