<!--
  fovea: the AV-ALOHA simulation (docs/av-aloha.md §1-§4; docs/sim.md has every number
  beside the original's). Assembled by fovea-sim (crates/fovea-sim/src/mjcf.rs): the double-brace
  placeholders are substituted at load time, the robot parts (assets/robot/) and the task file
  (assets/tasks/) are spliced in. `fovea sim export-mjcf` writes the assembled file, which plain
  MuJoCo (and the Python bench) loads unchanged.

  World frame: z up, table top at z = -0.0009; x runs left to right of the teleoperator, +y away
  from them; the camera arm stands at y = -0.513 and looks toward +y. Metres, radians, kg, s.
-->
<mujoco model="fovea_av_aloha">
  <compiler angle="radian" meshdir="{{MESHDIR}}" autolimits="true"/>

  <!-- The original sets no integrator (MuJoCo's Euler); `SceneConfig::integrator` switches. -->
  <option timestep="{{TIMESTEP}}" integrator="{{INTEGRATOR}}" cone="elliptic" impratio="100" noslip_iterations="3">
    <flag multiccd="enable"/>
  </option>

  <!-- znear is relative to the extent: 0.05 x 0.6 = 0.03 m. -->
  <statistic center="0 -0.1 0.2" extent="0.6" meansize="0.05"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="90" elevation="-20" offwidth="{{OFFWIDTH}}" offheight="{{OFFHEIGHT}}"/>
    <!-- Visual profile (fovea-sim): the original's shadow map 8192 and MuJoCo's 4x multisampling
         in `quality`; none in `cpu`, where they cost ~20x on llvmpipe. -->
    <quality shadowsize="{{SHADOWSIZE}}" offsamples="{{OFFSAMPLES}}"/>
    <map znear="0.05"/>
  </visual>

  <default>
    <default class="vx300s">
      <joint axis="0 1 0" actuatorfrcrange="-35 35"/>
      <site group="4"/>
      <default class="waist">
        <joint axis="0 0 1" range="-3.14158 3.14158" damping="5.76"/>
        <position ctrlrange="-3.14158 3.14158" kp="43"/>
      </default>
      <default class="shoulder">
        <joint range="-1.5 1.25664" armature="0.395" frictionloss="2.0" damping="20.0" actuatorfrcrange="-144 144"/>
        <position ctrlrange="-1.5 1.25664" kp="265"/>
      </default>
      <default class="elbow">
        <joint range="-1.76278 1.6057" armature="0.383" frictionloss="1.15" damping="18.49" actuatorfrcrange="-59 59"/>
        <position ctrlrange="-1.76278 1.6057" kp="227"/>
      </default>
      <default class="forearm_roll">
        <joint axis="1 0 0" range="-1.57 1.57" armature="0.14" damping="6.78" actuatorfrcrange="-22 22"/>
        <position ctrlrange="-1.57 1.57" kp="78"/>
      </default>
      <default class="wrist_angle">
        <joint range="-1.8675 2.23402" armature="0.008" damping="6.28"/>
        <position ctrlrange="-1.8675 2.23402" kp="37"/>
      </default>
      <default class="wrist_rotate">
        <joint axis="1 0 0" range="-3.14158 3.14158" damping="1.2"/>
        <position ctrlrange="-3.14158 3.14158" kp="10.4"/>
      </default>
      <!-- The camera arm's wrist (docs/av-aloha.md §1.2). -->
      <default class="wrist_1_joint">
        <joint axis="1 0 0" range="-1.8675 2.23402" armature="0.008" damping="6.28"/>
        <position ctrlrange="-1.8675 2.23402" kp="37"/>
      </default>
      <default class="wrist_2_joint">
        <joint axis="0 -1 0" range="-3.14158 3.14158" damping="1.2"/>
        <position ctrlrange="-3.14158 3.14158" kp="10.4"/>
      </default>
      <default class="wrist_3_joint">
        <joint axis="0 0 -1" range="-3.14158 3.14158" damping="1.2"/>
        <position ctrlrange="-3.14158 3.14158" kp="10.4"/>
      </default>
      <!-- Fingers: metres of travel on the rail, 0 = finger bases touching at the rail centre. -->
      <default class="finger">
        <joint type="slide" armature="0.243" damping="40"/>
        <position ctrlrange="0.002 0.037" kp="2000" kv="124"/>
        <default class="left_finger">
          <joint range="0 0.041" axis="0 0 -1"/>
        </default>
        <default class="right_finger">
          <joint range="0 0.041" axis="0 0 -1"/>
        </default>
      </default>
      <default class="visual">
        <geom type="mesh" mass="0" group="2" material="black" contype="0" conaffinity="0"/>
      </default>
      <default class="collision">
        <geom group="3" type="mesh" condim="6" friction="1 0.005 0.0005" solref="0.01 1"/>
        <default class="sphere_collision">
          <geom type="sphere" size="0.0006" rgba="1 0 0 1"/>
        </default>
      </default>
    </default>
    <!-- The aluminium frame: visible (group 1) and collidable, as in the original. -->
    <default class="frame">
      <geom group="1" type="box" material="black"/>
    </default>
  </default>

  <asset>
    <material name="black" rgba="0.15 0.15 0.15 1"/>
    <material name="metal" rgba="0.517 0.529 0.537 1"/>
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
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
    <!-- The original's table texture (small_meta_table_diffuse.png) is not distributed: a plain
         dark laminate stands in. -->
    <material name="table" rgba="0.36 0.34 0.32 1"/>
  </asset>

  <worldbody>
    <!-- One light (docs/av-aloha.md §1.4); the `lighting` variant turns it into a random spot light. -->
    <light name="light" pos="0 1 1.5" dir="0 0 -1" type="directional"/>
    <site name="origin" pos="0 0 0" group="5"/>
    <site name="worldref" pos="0 0 -0.75" group="5"/>

    <!-- Table 1.21 x 0.76 x 0.75 m: one collision box (top at z = -0.0009) and visual top and legs. -->
    <geom name="table" class="collision" type="box" pos="0 0 -0.1009" size="0.61 0.37 0.1"/>
    <geom class="visual" type="box" material="table" pos="0 0 -0.0159" size="0.605 0.38 0.015"/>
    <geom class="visual" type="box" material="table" pos="-0.56 -0.33 -0.39" size="0.025 0.025 0.36"/>
    <geom class="visual" type="box" material="table" pos="0.56 -0.33 -0.39" size="0.025 0.025 0.36"/>
    <geom class="visual" type="box" material="table" pos="-0.56 0.33 -0.39" size="0.025 0.025 0.36"/>
    <geom class="visual" type="box" material="table" pos="0.56 0.33 -0.39" size="0.025 0.025 0.36"/>

    <camera name="overhead_cam" pos="0 -0.303794 1.02524" fovy="58" mode="fixed" quat="0.976332 0.216277 0 0"/>
    <camera name="worms_eye_cam" pos="0 -0.377167 0.0316055" fovy="58" mode="fixed" quat="0.672659 0.739953 0 0"/>
    <camera name="teleoperator_pov" pos="0 -1.354 0.685" xyaxes="1 0 0 0 0.2 0.8"/>
    <camera name="collaborator_pov" pos="0 1.5 0.8" xyaxes="-1 0 0 0 -0.2 0.8"/>

    <!-- The aluminium frame. The original's extrusion meshes are not distributed; each is a box of
         its profile (20 x 20 or 20 x 40 mm) and length along the line the original places it on. -->
    <geom class="frame" pos="0 -0.361 1.03" size="0.44 0.01 0.02"/>
    <geom class="frame" pos="-0.43 -0.361 0.52" size="0.01 0.02 0.5"/>
    <geom class="frame" pos="0.43 -0.361 0.52" size="0.01 0.02 0.5"/>
    <geom class="frame" pos="-0.6 -0.371 0.32" size="0.01 0.01 0.3"/>
    <geom class="frame" pos="0.6 -0.371 0.32" size="0.01 0.01 0.3"/>
    <geom class="frame" pos="-0.515 -0.371 0.61" size="0.075 0.01 0.01"/>
    <geom class="frame" pos="0.515 -0.371 0.61" size="0.075 0.01 0.01"/>
    <geom class="frame" pos="0 -0.391 -0.01" size="0.61 0.01 0.01"/>
    <geom class="frame" pos="0 0.369 0.01" size="0.61 0.01 0.01"/>
    <geom class="frame" pos="-0.43 -0.141 0.01" size="0.01 0.5 0.01"/>
    <geom class="frame" pos="0.43 -0.141 0.01" size="0.01 0.5 0.01"/>
    <geom class="frame" pos="-0.6 -0.141 0.01" size="0.01 0.5 0.01"/>
    <geom class="frame" pos="0.6 -0.141 0.01" size="0.01 0.5 0.01"/>
    <geom class="frame" pos="-0.515 -0.066 0.01" size="0.075 0.01 0.01"/>
    <geom class="frame" pos="0.515 -0.066 0.01" size="0.075 0.01 0.01"/>
    <geom class="frame" pos="-0.515 -0.631 0.01" size="0.075 0.01 0.01"/>
    <geom class="frame" pos="0.515 -0.631 0.01" size="0.075 0.01 0.01"/>
    <geom class="frame" pos="0 -0.418 0.01" size="0.42 0.01 0.01"/>
    <geom class="frame" pos="0 -0.6 0.01" size="0.42 0.01 0.01"/>
    <geom class="frame" pos="-0.43 -0.18 0.06" quat="0.923 0.382 0 0" size="0.01 0.01 0.085" material="metal"/>
    <geom class="frame" pos="0.43 -0.18 0.06" quat="0.923 0.382 0 0" size="0.01 0.01 0.085" material="metal"/>
    <geom class="frame" pos="-0.6 -0.2 0.06" quat="0.923 0.382 0 0" size="0.01 0.01 0.085" material="metal"/>
    <geom class="frame" pos="0.6 -0.2 0.06" quat="0.923 0.382 0 0" size="0.01 0.01 0.085" material="metal"/>
    <!-- Overhead and worm's-eye mounts with their D405 bodies, just behind each camera. -->
    <geom class="frame" pos="0 -0.351 1.03" size="0.03 0.03 0.005"/>
    <geom class="frame" pos="0 -0.308 1.0368" quat="0.976332 0.216277 0 0" size="0.021 0.021 0.0115"/>
    <geom class="frame" pos="0 -0.391 -0.005" size="0.03 0.02 0.005"/>
    <geom class="frame" pos="0 -0.389 0.030" quat="0.672659 0.739953 0 0" size="0.021 0.021 0.0115"/>

{{GRIPPER_ARM_LEFT}}
{{GRIPPER_ARM_RIGHT}}
{{CAMERA_ARM}}
{{TASK}}
  </worldbody>

  <contact>
    <exclude body1="left_base_link" body2="left_shoulder_link"/>
    <exclude body1="right_base_link" body2="right_shoulder_link"/>
    <exclude body1="middle_base_link" body2="middle_shoulder_link"/>
  </contact>

  <equality>
    <!-- Each gripper's second finger mirrors the first: one actuator drives both. -->
    <joint joint1="left_left_finger" joint2="left_right_finger" polycoef="0 1 0 0 0"/>
    <joint joint1="right_left_finger" joint2="right_right_finger" polycoef="0 1 0 0 0"/>
  </equality>

  <!-- 21 position actuators: [left 6 joints, left gripper, right 6 joints, right gripper,
       camera arm 7] (docs/av-aloha.md §2.5). -->
  <actuator>
    <position name="left_waist" class="waist" joint="left_waist"/>
    <position name="left_shoulder" class="shoulder" joint="left_shoulder"/>
    <position name="left_elbow" class="elbow" joint="left_elbow"/>
    <position name="left_forearm_roll" class="forearm_roll" joint="left_forearm_roll"/>
    <position name="left_wrist_angle" class="wrist_angle" joint="left_wrist_angle"/>
    <position name="left_wrist_rotate" class="wrist_rotate" joint="left_wrist_rotate"/>
    <position name="left_gripper" class="finger" joint="left_left_finger"/>
    <position name="right_waist" class="waist" joint="right_waist"/>
    <position name="right_shoulder" class="shoulder" joint="right_shoulder"/>
    <position name="right_elbow" class="elbow" joint="right_elbow"/>
    <position name="right_forearm_roll" class="forearm_roll" joint="right_forearm_roll"/>
    <position name="right_wrist_angle" class="wrist_angle" joint="right_wrist_angle"/>
    <position name="right_wrist_rotate" class="wrist_rotate" joint="right_wrist_rotate"/>
    <position name="right_gripper" class="finger" joint="right_left_finger"/>
    <position name="middle_waist" class="waist" joint="middle_waist"/>
    <position name="middle_shoulder" class="shoulder" joint="middle_shoulder"/>
    <position name="middle_elbow" class="elbow" joint="middle_elbow"/>
    <position name="middle_forearm_roll" class="forearm_roll" joint="middle_forearm_roll"/>
    <position name="middle_wrist_1_joint" class="wrist_1_joint" joint="middle_wrist_1_joint"/>
    <position name="middle_wrist_2_joint" class="wrist_2_joint" joint="middle_wrist_2_joint"/>
    <position name="middle_wrist_3_joint" class="wrist_3_joint" joint="middle_wrist_3_joint"/>
  </actuator>
</mujoco>
