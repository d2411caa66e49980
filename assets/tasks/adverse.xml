<!-- "adverse" variant (SPEC §2): one ellipsoid in the needle's own green, a different shape. -->
<body name="distractor/adverse" pos="0.22 0.12 0.012">
  <freejoint name="distractor/adverse"/>
  <geom name="distractor/adverse" class="object" type="ellipsoid" size="0.04 0.014 0.012" rgba="0.1 0.75 0.15 1" mass="0.02"/>
</body>
