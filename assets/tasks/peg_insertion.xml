<!--
  peg_insertion (docs/av-aloha.md §5.3, §6.1): a red peg (12 cm long, 2 x 2 cm) and a blue socket
  (a square tube 12 cm long along x, inner 3.6 x 3.6 cm) with the sensor "pin" at its centre,
  the three distractors and the adverse object. Names as the original's (G). Reset (fovea-sim,
  task/peg_insertion/) places every body; the poses below are only the defaults.

  The pin is G's (half length 0.02: the peg must enter 4 cm to reach it; H and A had 0.04). As
  thread-needle's pins it takes no part in collisions (docs/sim.md), and it keeps the
  original's mass (no mass given: density 1000, 0.016 kg, part of the socket's body).
  The original's XML notes that the peg's solref differs from the one its data was collected
  with; the value is the file's, (0.01, 1).
-->
<body name="peg" pos="0.15 0 0.01">
  <freejoint name="peg_joint"/>
  <geom name="peg" type="box" size="0.06 0.01 0.01" rgba="1 0 0 1" friction="0.5" solref="0.01 1"/>
</body>

<body name="hole" pos="-0.15 0 0.021">
  <freejoint name="hole_joint"/>
  <geom name="hole-1" type="box" size="0.06 0.018 0.002" pos="0 0 -0.02" rgba="0 0 1 1" friction="0.5"/>
  <geom name="hole-2" type="box" size="0.06 0.018 0.002" pos="0 0 0.02" rgba="0 0 1 1" friction="0.5"/>
  <geom name="hole-3" type="box" size="0.06 0.002 0.018" pos="0 0.02 0" rgba="0 0 1 1" friction="0.5"/>
  <geom name="hole-4" type="box" size="0.06 0.002 0.018" pos="0 -0.02 0" rgba="0 0 1 1" friction="0.5"/>
  <geom name="pin" type="box" size="0.02 0.01 0.01" contype="0" conaffinity="0" group="3" rgba="1 0 0 0"/>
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
