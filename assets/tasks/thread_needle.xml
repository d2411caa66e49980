<!--
  Thread-needle task (SPEC §2): a green needle (10 x 2 x 2 cm) on a free joint and a pink slotted
  block whose slot is 3 cm wide (y) and 3 cm high (z 0.035..0.065) and 2 cm deep (x). The wall
  stops at z 0.08, low enough that a top-down grasp's fingers pass over it while the needle
  goes through.
  Block frame: origin on the table at the block centre; the needle passes along x.
  Reset places both (fovea-sim, task/thread_needle.rs); the poses below are only the defaults.
-->
<body name="needle" pos="0.175 0.04 0.01">
  <freejoint name="needle"/>
  <geom name="needle" class="object" type="box" size="0.05 0.01 0.01" rgba="0.1 0.75 0.15 1" mass="0.02" friction="1 0.005 0.0005"/>
</body>
<body name="block" pos="0 0.04 0">
  <freejoint name="block"/>
  <geom name="block/base" class="object" type="box" pos="0 0 0.005" size="0.04 0.07 0.005" rgba="0.92 0.45 0.65 1" mass="0.4"/>
  <geom name="block/post_pos_y" class="object" type="box" pos="0 0.025 0.045" size="0.01 0.01 0.035" rgba="0.92 0.45 0.65 1" mass="0.05"/>
  <geom name="block/post_neg_y" class="object" type="box" pos="0 -0.025 0.045" size="0.01 0.01 0.035" rgba="0.92 0.45 0.65 1" mass="0.05"/>
  <geom name="block/lower" class="object" type="box" pos="0 0 0.0225" size="0.01 0.015 0.0125" rgba="0.92 0.45 0.65 1" mass="0.03"/>
  <geom name="block/upper" class="object" type="box" pos="0 0 0.0725" size="0.01 0.015 0.0075" rgba="0.92 0.45 0.65 1" mass="0.03"/>
</body>
