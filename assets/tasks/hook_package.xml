<!--
  hook_package (docs/av-aloha.md §5.5, §6.1): a wall at y 0.30 with a blue hook sticking out of
  it 10 cm toward the robot and rising 15.5 deg (a free body damped by 1e9, so it stays where
  the reset puts it), and a red package (10 x 3 x 10 cm, density 500) with a 2 x 2 cm loop on
  top; the sensors "pin-hook" (along the hook) and "pin-package" (the loop's opening), the three
  distractors and the adverse object. Names as the original's (G). Reset (fovea-sim,
  task/hook_package/) places every body; the poses below are only the defaults. As
  thread-needle's, the pins take no part in collisions (docs/sim.md).
-->
<body name="wall" pos="0 0 0">
  <geom name="wall" type="box" size="0.4 0.01 0.3" pos="0 0.31 0.3" rgba="0.4 0.4 0.4 1" friction="0.5"/>
</body>

<body name="hook" pos="0 0.3 0.2">
  <joint name="hook_joint" type="free" damping="1e9" armature="0.001"/>
  <geom name="hook" type="cylinder" size="0.006 0.1" euler="1.3 0 0" rgba="0 0 1 1" friction="0.01" solref="0.01 1"/>
  <geom name="pin-hook" type="cylinder" size="0.005 0.075" euler="1.3 0 0" contype="0" conaffinity="0" group="3" rgba="0 1 0 0"/>
</body>

<body name="package" pos="0 0 0">
  <freejoint name="package_joint"/>
  <geom name="package-1" type="box" size="0.05 0.015 0.05" pos="0 -0.01 0.05" rgba="1 0 0 1" friction="0.5" density="500"/>
  <geom name="package-2" type="box" size="0.005 0.005 0.015" pos="-0.015 0 0.115" rgba="1 0 0 1" friction="0.01" solref="0.01 1"/>
  <geom name="package-3" type="box" size="0.005 0.005 0.015" pos="0.015 0 0.115" rgba="1 0 0 1" friction="0.01" solref="0.01 1"/>
  <geom name="package-4" type="box" size="0.02 0.005 0.005" pos="0 0 0.125" rgba="1 0 0 1" friction="0.01" solref="0.01 1"/>
  <geom name="pin-package" type="box" size="0.01 0.003 0.01" pos="0 0 0.11" mass="0" contype="0" conaffinity="0" group="3" rgba="0 1 0 0"/>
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
