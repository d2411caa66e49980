<!--
  fovea: AV-ALOHA-style bimanual robot (SPEC §2).
  Assembled by fovea-sim (crates/fovea-sim/src/mjcf.rs): the double-brace placeholders are
  substituted at load time, the robot parts (assets/robot/) and the task files (assets/tasks/)
  are spliced in. `fovea sim export-mjcf`
  writes the assembled file, which plain MuJoCo (and the Python bench) loads unchanged.

  World frame: z up, table top at z = 0, the camera arm at y < 0 looks toward +y;
  the left gripper arm sits at x < 0. Units: metres, radians, kilograms, seconds.
-->
<mujoco model="fovea_av_aloha">
  <compiler angle="radian" meshdir="{{MESHDIR}}" autolimits="true"/>

  <!-- Contact settings that keep the small needle stable in the grippers (SPEC §2). The
       gripper's velocity gain (kv 124 on 35 g fingers) is unstable under explicit Euler at 2 ms:
       implicitfast integrates actuator and joint damping implicitly. -->
  <option timestep="{{TIMESTEP}}" integrator="implicitfast" cone="elliptic" impratio="100" noslip_iterations="3">
    <flag multiccd="enable"/>
  </option>

  <visual>
    <global offwidth="{{OFFWIDTH}}" offheight="{{OFFHEIGHT}}"/>
    <!-- Visual profile set by fovea-sim: shadows and multisampling cost ~20x on llvmpipe. -->
    <quality shadowsize="{{SHADOWSIZE}}" offsamples="{{OFFSAMPLES}}"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.35 0.35 0.35" specular="0.1 0.1 0.1"/>
    <map znear="0.01" zfar="10"/>
  </visual>

  <default>
    <default class="robot">
      <!-- Robot collision geoms (SPEC §2): condim 6, friction (1, 0.005, 0.0005), solref (0.01, 1). -->
      <geom condim="6" friction="1 0.005 0.0005" solref="0.01 1" contype="1" conaffinity="1" rgba="0.12 0.12 0.13 1"/>
      <joint damping="1"/>
      <position ctrllimited="true" forcelimited="true" forcerange="-35 35"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <!-- Joint gains (SPEC §2): position actuator kp, joint damping, armature, friction loss, force range. -->
      <default class="waist">
        <joint axis="0 0 1" range="-3.14158 3.14158" damping="5.76"/>
        <position kp="43" ctrlrange="-3.14158 3.14158"/>
      </default>
      <default class="shoulder">
        <joint axis="0 1 0" range="-1.5 1.25664" damping="20" armature="0.395" frictionloss="2"/>
        <position kp="265" ctrlrange="-1.5 1.25664" forcerange="-144 144"/>
      </default>
      <default class="elbow">
        <joint axis="0 1 0" range="-1.76278 1.6057" damping="18.49" armature="0.383" frictionloss="1.15"/>
        <position kp="227" ctrlrange="-1.76278 1.6057" forcerange="-59 59"/>
      </default>
      <default class="forearm_roll">
        <joint axis="1 0 0" range="-1.57 1.57" damping="6.78"/>
        <position kp="78" ctrlrange="-1.57 1.57" forcerange="-22 22"/>
      </default>
      <default class="wrist_angle">
        <joint axis="0 1 0" range="-1.8675 2.23402" damping="6.28"/>
        <position kp="37" ctrlrange="-1.8675 2.23402"/>
      </default>
      <default class="wrist_rotate">
        <joint axis="1 0 0" range="-3.14158 3.14158" damping="1.2"/>
        <position kp="10.4" ctrlrange="-3.14158 3.14158"/>
      </default>
      <!-- Camera-arm wrist (SPEC §2): pitch -1.8675..2.234, then yaw and roll over ±π. -->
      <default class="cam_wrist_pitch">
        <joint axis="0 1 0" range="-1.8675 2.234" damping="6.28"/>
        <position kp="37" ctrlrange="-1.8675 2.234"/>
      </default>
      <default class="cam_wrist_yaw">
        <joint axis="0 0 1" range="-3.14159 3.14159" damping="1.2"/>
        <position kp="10.4" ctrlrange="-3.14159 3.14159"/>
      </default>
      <default class="cam_wrist_roll">
        <joint axis="1 0 0" range="-3.14159 3.14159" damping="1.2"/>
        <position kp="10.4" ctrlrange="-3.14159 3.14159"/>
      </default>
      <!-- Parallel gripper: two coupled slide fingers, opening 0.002..0.037 m per finger. -->
      <default class="finger">
        <joint type="slide" range="0.002 0.037" damping="1" armature="0.01"/>
        <position kp="2000" kv="124" ctrlrange="0.002 0.037" forcerange="-200 200"/>
      </default>
      <default class="pad">
        <!-- Tiny spheres on the finger pads give a stable multi-point grasp of the thin needle. -->
        <geom type="sphere" size="0.0006" rgba="0.3 0.3 0.3 1" priority="1"/>
      </default>
    </default>
    <default class="object">
      <geom condim="6" friction="1 0.005 0.0005" solref="0.01 1"/>
    </default>
  </default>

  <asset>
    <mesh name="vx300s_1_base" file="vx300s_1_base.stl" scale="0.001 0.001 0.001"/>
    <mesh name="vx300s_2_shoulder" file="vx300s_2_shoulder.stl" scale="0.001 0.001 0.001"/>
    <mesh name="vx300s_3_upper_arm" file="vx300s_3_upper_arm.stl" scale="0.001 0.001 0.001"/>
    <mesh name="vx300s_4_upper_forearm" file="vx300s_4_upper_forearm.stl" scale="0.001 0.001 0.001"/>
    <mesh name="vx300s_5_lower_forearm" file="vx300s_5_lower_forearm.stl" scale="0.001 0.001 0.001"/>
    <mesh name="vx300s_6_wrist" file="vx300s_6_wrist.stl" scale="0.001 0.001 0.001"/>
    <mesh name="vx300s_7_gripper" file="vx300s_7_gripper.stl" scale="0.001 0.001 0.001"/>
    <mesh name="vx300s_8_gripper_prop" file="vx300s_8_gripper_prop.stl" scale="0.001 0.001 0.001"/>
    <mesh name="vx300s_9_gripper_bar" file="vx300s_9_gripper_bar.stl" scale="0.001 0.001 0.001"/>
    <mesh name="vx300s_10_finger_left" file="vx300s_10_custom_finger_left.stl" scale="0.001 0.001 0.001"/>
    <mesh name="vx300s_10_finger_right" file="vx300s_10_custom_finger_right.stl" scale="0.001 0.001 0.001"/>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.46 0.46 0.48" rgb2="0.42 0.42 0.44"/>
    <material name="table" texture="grid" texrepeat="12 8" reflectance="0"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.6 0.68" rgb2="0.18 0.2 0.24" width="64" height="64"/>
  </asset>

  <worldbody>
    <!-- Lights: the "lighting" variant changes their direction and colour at reset. -->
    <light name="key" directional="true" pos="-1 -1 1.5" dir="1 1 -1.5" diffuse="0.45 0.45 0.45" specular="0.2 0.2 0.2" castshadow="true"/>
    <light name="fill" directional="true" pos="1 -1 1.5" dir="-1 1 -1.5" diffuse="0.3 0.3 0.3" specular="0.1 0.1 0.1" castshadow="false"/>
    <light name="back" directional="true" pos="0 1 1.5" dir="0 -1 -1.5" diffuse="0.25 0.25 0.25" specular="0.1 0.1 0.1" castshadow="false"/>

    <!-- Table: top at z = 0. -->
    <geom name="table" type="box" pos="0 -0.09 -0.02" size="0.7 0.55 0.02" material="table" condim="3" friction="1 0.005 0.0001"/>
    <geom name="floor" type="plane" pos="0 0 -0.76" size="3 3 0.1" rgba="0.25 0.25 0.27 1" contype="0" conaffinity="0"/>

    <!-- Scene cameras (SPEC §2): overhead and a low worm's-eye view, fovy 58°. -->
    <camera name="overhead_cam" pos="0 -0.02 0.95" xyaxes="1 0 0 0 1 0" fovy="58"/>
    <camera name="worms_eye_cam" pos="0 -0.36 0.04" xyaxes="1 0 0 0 -0.174 0.985" fovy="58"/>

{{GRIPPER_ARM_LEFT}}
{{GRIPPER_ARM_RIGHT}}
{{CAMERA_ARM}}
{{TASK}}
  </worldbody>

  <equality>
    <!-- Each gripper's second finger mirrors the first: one actuator drives both. -->
    <joint name="left/finger_coupling" joint1="left/left_finger" joint2="left/right_finger" polycoef="0 1 0 0 0" solref="0.005 1"/>
    <joint name="right/finger_coupling" joint1="right/left_finger" joint2="right/right_finger" polycoef="0 1 0 0 0" solref="0.005 1"/>
  </equality>

  <contact>
    <!-- Neighbouring links of a serial arm touch at their joints; do not let them collide. -->
    <exclude body1="left/base_link" body2="left/shoulder_link"/>
    <exclude body1="right/base_link" body2="right/shoulder_link"/>
    <exclude body1="camera/base_link" body2="camera/shoulder_link"/>
  </contact>

  <!-- 21 position actuators in the SPEC §2 order:
       [left 6 joints, left gripper, right 6 joints, right gripper, camera arm 7]. -->
  <actuator>
    <position name="left/waist" class="waist" joint="left/waist"/>
    <position name="left/shoulder" class="shoulder" joint="left/shoulder"/>
    <position name="left/elbow" class="elbow" joint="left/elbow"/>
    <position name="left/forearm_roll" class="forearm_roll" joint="left/forearm_roll"/>
    <position name="left/wrist_angle" class="wrist_angle" joint="left/wrist_angle"/>
    <position name="left/wrist_rotate" class="wrist_rotate" joint="left/wrist_rotate"/>
    <position name="left/gripper" class="finger" joint="left/left_finger"/>
    <position name="right/waist" class="waist" joint="right/waist"/>
    <position name="right/shoulder" class="shoulder" joint="right/shoulder"/>
    <position name="right/elbow" class="elbow" joint="right/elbow"/>
    <position name="right/forearm_roll" class="forearm_roll" joint="right/forearm_roll"/>
    <position name="right/wrist_angle" class="wrist_angle" joint="right/wrist_angle"/>
    <position name="right/wrist_rotate" class="wrist_rotate" joint="right/wrist_rotate"/>
    <position name="right/gripper" class="finger" joint="right/left_finger"/>
    <position name="camera/waist" class="waist" joint="camera/waist"/>
    <position name="camera/shoulder" class="shoulder" joint="camera/shoulder"/>
    <position name="camera/elbow" class="elbow" joint="camera/elbow"/>
    <position name="camera/forearm_roll" class="forearm_roll" joint="camera/forearm_roll"/>
    <position name="camera/wrist_pitch" class="cam_wrist_pitch" joint="camera/wrist_pitch"/>
    <position name="camera/wrist_yaw" class="cam_wrist_yaw" joint="camera/wrist_yaw"/>
    <position name="camera/wrist_roll" class="cam_wrist_roll" joint="camera/wrist_roll"/>
  </actuator>
</mujoco>
