<!--
  slot_insertion (docs/av-aloha.md §5.4, §6.1): a green stick (34 x 2.6 x 4 cm) that both
  grippers carry into a slot (two 50 kg walls 20 cm long leaving a 3.4 cm channel), with the
  sensor pins "pin-slot" (the channel's centre, near the table) and "pin-stick" (the stick's
  bottom centre); the three distractors and the adverse object. Names as the original's (G).
  Reset (fovea-sim, task/slot_insertion/) places every body; the poses below are only the
  defaults. As thread-needle's, the pins take no part in collisions (docs/sim.md).
-->
<body name="slot" pos="0 0.1 0">
  <freejoint name="slot_joint"/>
  <geom name="slot-1" type="box" size="0.1 0.015 0.02" pos="0 0.032 0.02" mass="50" rgba="0.8 0.4 0.4 1" friction="0.05"/>
  <geom name="slot-2" type="box" size="0.1 0.015 0.02" pos="0 -0.032 0.02" mass="50" rgba="0.8 0.4 0.4 1" friction="0.05"/>
  <geom name="pin-slot" type="box" size="0.07 0.015 0.005" pos="0 0 0.01" mass="0" contype="0" conaffinity="0" group="3" rgba="1 0 0 0"/>
</body>

<body name="stick" pos="0 -0.1 0">
  <freejoint name="stick_joint"/>
  <geom name="stick" type="box" size="0.17 0.013 0.02" pos="0 0 0.02" rgba="0.4 0.8 0.4 1"/>
  <geom name="pin-stick" type="box" size="0.02 0.013 0.005" pos="0 0 0.01" mass="0" contype="0" conaffinity="0" group="3" rgba="1 0 0 0"/>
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
  <geom name="adverse" type="ellipsoid" size="0.01 0.015 0.005" pos="0 0 0.005" rgba="0.4 0.8 0.4 1"/>
</body>
