<!--
  thread_needle (docs/av-aloha.md §5.2, §6.1): the slotted wall, the needle, the three
  distractors and the adverse object. Names as the original's. Reset (fovea-sim,
  task/thread_needle.rs) places every body; the poses below are only the defaults.

  Wall frame: origin on the table at the wall's centre; the wall is a 2 cm thick slab across x,
  20 cm long in y, 8.5 cm high; its 3 x 3 cm hole (y -0.015..0.015, z 0.035..0.065) runs along x.
  "pin-" geoms are sensors. The original gives them gap="100", which under its MuJoCo 3.3 makes
  an overlap appear in the contact list without any force. MuJoCo 3.17 reads gap the other way
  (inactive contacts out to 100 m, overlaps active: measured, docs/sim.md), so here the pins take
  no part in collisions at all and fovea-sim tests their overlaps with mj_geomDistance.
-->
<body name="wall" pos="0 0 0">
  <freejoint name="wall_joint"/>
  <geom name="wall-1" type="box" size="0.05 0.1 0.01" pos="0 0 0.01" mass="100" rgba="0.8 0.4 0.4 1" friction="0.01"/>
  <geom name="wall-2" type="box" size="0.01 0.0425 0.0425" pos="0 0.0575 0.0425" mass="1" rgba="0.8 0.4 0.4 1" friction="0.01"/>
  <geom name="wall-3" type="box" size="0.01 0.0425 0.0425" pos="0 -0.0575 0.0425" mass="1" rgba="0.8 0.4 0.4 1" friction="0.01"/>
  <geom name="wall-4" type="box" size="0.01 0.015 0.0175" pos="0 0 0.0175" mass="1" rgba="0.8 0.4 0.4 1" friction="0.01"/>
  <geom name="wall-5" type="box" size="0.01 0.015 0.01" pos="0 0 0.075" mass="1" rgba="0.8 0.4 0.4 1" friction="0.01"/>
  <geom name="pin-wall" type="box" size="0.01 0.01 0.01" pos="0 0 0.05" mass="0" contype="0" conaffinity="0" group="3" rgba="1 0 0 0"/>
</body>

<body name="needle" pos="0.15 0 0">
  <freejoint name="needle_joint"/>
  <geom name="needle" type="box" size="0.05 0.01 0.01" pos="0 0 0.01" rgba="0.4 0.8 0.4 1" friction="1" solref="0.01 1"/>
  <geom name="pin-needle" type="box" size="0.003 0.01 0.01" pos="0 0 0.01" mass="0" contype="0" conaffinity="0" group="3" rgba="1 0 0 0"/>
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
