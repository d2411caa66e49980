<!--
  color_cubes (docs/av-aloha.md §5.7, §6.1): cube transfer of one of three 3 cm cubes — red,
  blue, yellow — the one the episode's prompt names, and three parked distractors (in this
  task's own colours; the original's color_cubes has no adverse object). Names as the
  original's. Reset (fovea-sim, task/color_cubes/) places every body; the poses below are only
  the defaults. Each cube's geom sits 2 cm above its body origin, as in the original.
-->
<body name="red_cube" pos="-0.08 0.1 0">
  <freejoint name="red_cube_joint"/>
  <geom name="red_cube" type="box" size="0.015 0.015 0.015" pos="0 0 0.02" rgba="1 0 0 1" solref="0.01 1"/>
</body>
<body name="blue_cube" pos="0 0.1 0">
  <freejoint name="blue_cube_joint"/>
  <geom name="blue_cube" type="box" size="0.015 0.015 0.015" pos="0 0 0.02" rgba="0 0 1 1" solref="0.01 1"/>
</body>
<body name="yellow_cube" pos="0.08 0.1 0">
  <freejoint name="yellow_cube_joint"/>
  <geom name="yellow_cube" type="box" size="0.015 0.015 0.015" pos="0 0 0.02" rgba="1 1 0.02 1" solref="0.01 1"/>
</body>

<!-- Parked under the table with collisions off at every reset; the distractors variant
     switches them on and places them with the cubes (docs/av-aloha.md §6.1). -->
<body name="distractor1" pos="0 0 -1">
  <freejoint name="distractor1_joint"/>
  <geom name="distractor1" type="box" size="0.015 0.015 0.01" pos="0 0 0.01" rgba="0 1 0.3 1"/>
</body>
<body name="distractor2" pos="0 0 -1">
  <freejoint name="distractor2_joint"/>
  <geom name="distractor2" type="cylinder" size="0.015 0.01" pos="0 0 0.01" rgba="0.4 0 0.8 1"/>
</body>
<body name="distractor3" pos="0 0 -1">
  <freejoint name="distractor3_joint"/>
  <geom name="distractor3" type="ellipsoid" size="0.02 0.02 0.01" pos="0 0 0.01" rgba="0 0.3 0.3 1"/>
</body>
