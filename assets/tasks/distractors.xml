<!-- "distractors" variant (SPEC §2): three collidable objects, placed by rejection sampling at reset. -->
<body name="distractor/box" pos="0.25 -0.05 0.015">
  <freejoint name="distractor/box"/>
  <geom name="distractor/box" class="object" type="box" size="0.015 0.015 0.015" rgba="0.95 0.85 0.1 1" mass="0.03"/>
</body>
<body name="distractor/cylinder" pos="0.25 0.05 0.02">
  <freejoint name="distractor/cylinder"/>
  <geom name="distractor/cylinder" class="object" type="cylinder" size="0.015 0.02" rgba="0.85 0.1 0.85 1" mass="0.03"/>
</body>
<body name="distractor/ellipsoid" pos="0.25 0.15 0.015">
  <freejoint name="distractor/ellipsoid"/>
  <geom name="distractor/ellipsoid" class="object" type="ellipsoid" size="0.03 0.018 0.015" rgba="0.1 0.85 0.9 1" mass="0.03"/>
</body>
