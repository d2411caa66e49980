<!--
  cube_transfer (docs/av-aloha.md §5.7, §6.1): a red 3 cm cube that the right gripper picks
  up and hands to the left, and the parked distractors and adverse object. Names as the
  original's. Reset (fovea-sim, task/cube_transfer/) places every body; the poses below are only
  the defaults. The cube's geom sits 2 cm above its body origin, as in the original.
-->
<body name="cube" pos="0 0.1 0">
  <freejoint name="cube_joint"/>
  <geom name="cube" type="box" size="0.015 0.015 0.015" pos="0 0 0.02" rgba="1 0 0 1" solref="0.01 1"/>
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
