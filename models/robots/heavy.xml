<!--
  "heavy": a heavy robot on large wheels with a wide track, sensors mounted high and
  splayed slightly outwards. Differs from the reference in wheel radius (0.045 m vs
  0.03), track width (0.19 m vs 0.16), mass (3 kg vs 1.1) and inertia, tyre friction
  (1.2 vs 1.0), sensor height (0.2 m vs 0.08) and sensor angles (+-12, 32, 52, 72 deg
  vs +-10, 30, 50, 70). Same 0.1 m body radius.
  Frame: z = 0 is the floor, +x is forward. No free joint: the arena adds it.
-->
<mujoco model="heavy">
  <compiler angle="degree" autolimits="true"/>

  <default>
    <default class="heavy">
      <joint damping="0.001" armature="0.002"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0"/>
        <default class="wheel_visual">
          <geom type="cylinder" size="0.045 0.01" zaxis="0 1 0" rgba="0.1 0.1 0.1 1"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3"/>
        <default class="wheel">
          <!--
            Rubber tyre. The contact shape is a sphere of the wheel's radius: one smooth
            contact point with the floor (a cylinder's edge contacts make it chatter).
          -->
          <geom type="sphere" size="0.045" mass="0.05" friction="1.2 0.005 0.0001"
            rgba="0.1 0.1 0.1 1"/>
        </default>
        <default class="caster">
          <!-- condim 1 with priority over the floor: a frictionless ball, a passive caster. -->
          <geom type="sphere" size="0.015" condim="1" priority="1" mass="0.01"
            rgba="0.6 0.6 0.6 1"/>
        </default>
      </default>
      <default class="rangefinder">
        <site type="sphere" size="0.006" rgba="1 0.2 0.2 1" group="2"/>
      </default>
      <!-- Wheel angular velocity servo [rad/s]; kv in N m s / rad. -->
      <velocity kv="1.5" ctrlrange="-25 25" forcerange="-6 6"/>
    </default>
  </default>

  <worldbody>
    <body name="chassis" childclass="heavy">
      <inertial pos="0 0 0.13" mass="2.9" diaginertia="0.012 0.012 0.016"/>
      <geom name="chassis" class="collision" type="cylinder" size="0.1 0.085" pos="0 0 0.13"
        mass="0" rgba="0.2 0.45 0.8 1"/>
      <geom name="chassis_visual" class="visual" type="cylinder" size="0.1 0.085"
        pos="0 0 0.13" rgba="0.2 0.45 0.8 1"/>
      <geom name="nose" class="visual" type="box" size="0.02 0.01 0.002" pos="0.07 0 0.217"
        rgba="1 1 1 1"/>
      <geom name="caster_front" class="caster" pos="0.075 0 0.015"/>
      <geom name="caster_back" class="caster" pos="-0.075 0 0.015"/>

      <site name="range_m72" class="rangefinder" pos="0.03090 -0.09511 0.2" zaxis="0.309017 -0.951057 0"/>
      <site name="range_m52" class="rangefinder" pos="0.06157 -0.07880 0.2" zaxis="0.615661 -0.788011 0"/>
      <site name="range_m32" class="rangefinder" pos="0.08480 -0.05299 0.2" zaxis="0.848048 -0.529919 0"/>
      <site name="range_m12" class="rangefinder" pos="0.09781 -0.02079 0.2" zaxis="0.978148 -0.207912 0"/>
      <site name="range_p12" class="rangefinder" pos="0.09781 0.02079 0.2" zaxis="0.978148 0.207912 0"/>
      <site name="range_p32" class="rangefinder" pos="0.08480 0.05299 0.2" zaxis="0.848048 0.529919 0"/>
      <site name="range_p52" class="rangefinder" pos="0.06157 0.07880 0.2" zaxis="0.615661 0.788011 0"/>
      <site name="range_p72" class="rangefinder" pos="0.03090 0.09511 0.2" zaxis="0.309017 0.951057 0"/>

      <body name="left_wheel" pos="0 0.095 0.045">
        <joint name="left_wheel" type="hinge" axis="0 1 0"/>
        <geom name="left_wheel" class="wheel"/>
        <geom name="left_wheel_visual" class="wheel_visual"/>
      </body>
      <body name="right_wheel" pos="0 -0.095 0.045">
        <joint name="right_wheel" type="hinge" axis="0 1 0"/>
        <geom name="right_wheel" class="wheel"/>
        <geom name="right_wheel_visual" class="wheel_visual"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left_wheel" joint="left_wheel" class="heavy"/>
    <velocity name="right_wheel" joint="right_wheel" class="heavy"/>
  </actuator>

  <sensor>
    <!-- Order -70 .. +70 degrees; the two central rays are 1.25x longer. -->
    <rangefinder name="range_m72" site="range_m72" cutoff="0.6"/>
    <rangefinder name="range_m52" site="range_m52" cutoff="0.6"/>
    <rangefinder name="range_m32" site="range_m32" cutoff="0.6"/>
    <rangefinder name="range_m12" site="range_m12" cutoff="0.75"/>
    <rangefinder name="range_p12" site="range_p12" cutoff="0.75"/>
    <rangefinder name="range_p32" site="range_p32" cutoff="0.6"/>
    <rangefinder name="range_p52" site="range_p52" cutoff="0.6"/>
    <rangefinder name="range_p72" site="range_p72" cutoff="0.6"/>
  </sensor>
</mujoco>
