<!--
  pour_test_tube (docs/av-aloha.md §5.6, §6.1): a red ball (r 5 mm, almost frictionless) in the
  right-hand test tube "tube1", poured into the left-hand "tube2", whose sensor "pin" fills its
  inside; the three distractors and the adverse object. A tube is four translucent walls
  (3 x 0.7 x 10 cm, inside 2.3 x 2.3 cm) on a 4 x 4 x 1 cm floor. Names as the original's (G).
  Reset (fovea-sim, task/pour_test_tube/) places every body; the poses below are only the
  defaults. As thread-needle's, the pin takes no part in collisions (docs/sim.md).
-->
<body name="ball" pos="0.1 0 0">
  <joint name="ball_joint" type="free" armature="0.00000175"/>
  <geom name="ball" type="sphere" size="0.005" pos="0 0 0.04" rgba="1 0 0 1" friction="0.00001"/>
</body>

<body name="tube1" pos="0.1 0 0">
  <joint name="tube1_joint" type="free" armature="0.00001"/>
  <geom name="tube1-1" type="box" size="0.015 0.0035 0.05" pos="0 0.015 0.05" rgba="1 1 1 0.5" friction="0.6"/>
  <geom name="tube1-2" type="box" size="0.015 0.0035 0.05" pos="0.015 0 0.05" euler="0 0 1.57" rgba="1 1 1 0.5" friction="0.6"/>
  <geom name="tube1-3" type="box" size="0.015 0.0035 0.05" pos="0 -0.015 0.05" rgba="1 1 1 0.5" friction="0.6"/>
  <geom name="tube1-4" type="box" size="0.015 0.0035 0.05" pos="-0.015 0 0.05" euler="0 0 1.57" rgba="1 1 1 0.5" friction="0.6"/>
  <geom name="tube1-5" type="box" size="0.02 0.02 0.005" pos="0 0 0.005" rgba="1 1 1 0.5" friction="0.6"/>
</body>

<body name="tube2" pos="-0.1 0 0">
  <joint name="tube2_joint" type="free" armature="0.00001"/>
  <geom name="tube2-1" type="box" size="0.015 0.0035 0.05" pos="0 0.015 0.05" rgba="1 1 1 0.5" friction="0.6"/>
  <geom name="tube2-2" type="box" size="0.015 0.0035 0.05" pos="0.015 0 0.05" euler="0 0 1.57" rgba="1 1 1 0.5" friction="0.6"/>
  <geom name="tube2-3" type="box" size="0.015 0.0035 0.05" pos="0 -0.015 0.05" rgba="1 1 1 0.5" friction="0.6"/>
  <geom name="tube2-4" type="box" size="0.015 0.0035 0.05" pos="-0.015 0 0.05" euler="0 0 1.57" rgba="1 1 1 0.5" friction="0.6"/>
  <geom name="tube2-5" type="box" size="0.02 0.02 0.005" pos="0 0 0.005" rgba="1 1 1 0.5" friction="0.6"/>
  <geom name="pin" type="box" size="0.012 0.012 0.04" pos="0 0 0.045" mass="0" contype="0" conaffinity="0" group="3" rgba="1 0 0 0"/>
</body>

<!-- Parked under the table with collisions off at every reset; the distractors and adverse
     variants switch them on and place them (docs/av-aloha.md §6.1). -->
<body name="distractor1" pos="0 0 -1">
  <freejoint name="distractor1_joint"/>
  <geom name="distractor1" type="box" size="0.015 0.015 0.01" pos="0 0 0.01" rgba="1 1 0 1"/>
</body>
<body name="distractor2" pos="0 0 -1">
  <freejoint name="distractor2_joint"/>
  <geom name="distractor2" type="cylinder" size="0.015 0.01" pos="0 0 0.01" rgba="1 0 1 1"/>
</body>
<body name="distractor3" pos="0 0 -1">
  <freejoint name="distractor3_joint"/>
  <geom name="distractor3" type="ellipsoid" size="0.02 0.02 0.01" pos="0 0 0.01" rgba="0 1 1 1"/>
</body>
<body name="adverse" pos="0 0 -1">
  <freejoint name="adverse_joint"/>
  <geom name="adverse" type="ellipsoid" size="0.01 0.015 0.005" pos="0 0 0.005" rgba="1 0 0 1"/>
</body>
