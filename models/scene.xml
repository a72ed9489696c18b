<!-- The cart-pole with a floor, light and camera. Its numbers are placeholders that invpend
     replaces from a plant file; to see a plant's own model with a controller in the loop:
         invpend view quanser_ip01 --scenario pole_placement
     (the placeholder model alone: python -m mujoco.viewer --mjcf=models/scene.xml) -->
<mujoco model="cartpole scene">
  <include file="cartpole.xml"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="90" elevation="-15"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="top" pos="0 0 2" dir="0 0 -1"/>
    <geom name="floor" class="visual" type="plane" pos="0 0 -0.2" size="2 2 0.05" material="grid"/>
    <camera name="front" pos="0 -2.0 0.3" xyaxes="1 0 0 0 0 1"/>
  </worldbody>
</mujoco>
