<!--
  Cart-pole on a rack, driven by a DC motor through gearbox and pinion.

  Every physical value below is a placeholder: invpend.build_model(plant)
  overwrites it by element name from the plant file (models/plants/*.toml).
  Sizes of purely visual geoms are set from the plant too.

  Conventions: x along the track, positive to the right; z up; the hinge
  turns about +y, so a positive angle moves the pendulum's top toward +x.
  qpos = [x (m), theta (rad from upright)].
-->
<mujoco model="cartpole">
  <compiler angle="radian" autolimits="true"/>

  <!-- implicitfast: the motor's back-EMF is a stiff velocity-dependent force;
       this integrator treats it (and joint damping) implicitly. It is also
       one mjd_transitionFD accepts (RK4 is refused). -->
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81">
    <!-- autoreset off: a diverging run shows NaN (and stops with that reason)
         instead of MuJoCo silently resetting it to the initial state. -->
    <flag contact="disable" energy="enable" autoreset="disable"/>
  </option>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1"/>
    </default>
    <default class="slider">
      <!-- End stops: a stiff joint limit (4 ms time constant, critically damped). -->
      <joint type="slide" axis="1 0 0" limited="true" range="-0.45 0.45" damping="0" solreflimit="0.004 1"/>
    </default>
    <default class="hinge">
      <joint type="hinge" axis="0 1 0" limited="false" damping="0"/>
    </default>
  </default>

  <worldbody>
    <geom name="track" class="visual" type="box" pos="0 0 -0.03" size="0.5 0.01 0.005" rgba="0.45 0.45 0.5 1"/>
    <geom name="stop_left" class="visual" type="box" pos="-0.5 0 -0.01" size="0.005 0.02 0.02" rgba="0.8 0.2 0.2 1"/>
    <geom name="stop_right" class="visual" type="box" pos="0.5 0 -0.01" size="0.005 0.02 0.02" rgba="0.8 0.2 0.2 1"/>
    <body name="cart">
      <joint name="slider" class="slider"/>
      <!-- Only the mass matters: the slide joint does not rotate the cart. -->
      <inertial pos="0 0 0" mass="0.5" diaginertia="1e-4 1e-4 1e-4"/>
      <geom name="cart_box" class="visual" type="box" size="0.05 0.04 0.02" rgba="0.2 0.4 0.8 1"/>
      <body name="pendulum">
        <joint name="hinge" class="hinge"/>
        <!-- pos: centre of mass at com_distance above the pivot (upright);
             diaginertia: [I, I, axial] about the centre, I from the plant. -->
        <inertial pos="0 0 0.3" mass="0.2" diaginertia="6e-3 6e-3 1e-7"/>
        <geom name="rod" class="visual" type="capsule" fromto="0 0 0 0 0 0.6" size="0.006" rgba="0.9 0.6 0.1 1"/>
        <site name="tip" pos="0 0 0.6" size="0.01"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- gear = Kg / r [rad/m]: motor shaft angle per metre of cart travel.
         armature = Jm, reflected by MuJoCo as Jm * gear^2 on the slider. -->
    <dcmotor name="drive" joint="slider" gear="500" armature="4e-7"
             motorconst="0.008 0.008" resistance="2.6" ctrlrange="-6 6"/>
  </actuator>

  <keyframe>
    <key name="upright" qpos="0 0"/>
    <key name="hanging" qpos="0 3.141592653589793"/>
  </keyframe>
</mujoco>
