<mujoco model="air_engine scene">
  <include file="air_engine.xml"/>
  <visual>
    <global azimuth="120" elevation="-20"/>
  </visual>
  <worldbody>
    <light pos="0.3 -0.5 0.8" dir="-0.3 0.5 -0.8"/>
    <geom name="floor" type="plane" size="0.5 0.5 0.01" pos="0 0 -0.2" rgba="0.9 0.9 0.9 1" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
