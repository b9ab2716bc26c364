<!--
  "compact": a light robot on small, less grippy wheels with a narrow track and low
  sensors. Differs from the reference in wheel radius (0.02 m vs 0.03), track width
  (0.12 m vs 0.16), mass (0.6 kg vs 1.1) and inertia, tyre friction (0.7 vs 1.0) and
  sensor height (0.04 m vs 0.08). Same 0.1 m body radius and sensor layout.
  Frame: z = 0 is the floor, +x is forward. No free joint: the arena adds it.
-->
<mujoco model="compact">
  <compiler angle="degree" autolimits="true"/>

  <default>
    <default class="compact">
      <joint damping="0.001" armature="0.002"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0"/>
        <default class="wheel_visual">
          <geom type="cylinder" size="0.02 0.01" zaxis="0 1 0" rgba="0.1 0.1 0.1 1"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3"/>
        <default class="wheel">
          <!--
            Rubber tyre. The contact shape is a sphere of the wheel's radius: one smooth
            contact point with the floor (a cylinder's edge contacts make it chatter).
          -->
          <geom type="sphere" size="0.02" mass="0.05" friction="0.7 0.005 0.0001"
            rgba="0.1 0.1 0.1 1"/>
        </default>
        <default class="caster">
          <!-- condim 1 with priority over the floor: a frictionless ball, a passive caster. -->
          <geom type="sphere" size="0.008" condim="1" priority="1" mass="0.01"
            rgba="0.6 0.6 0.6 1"/>
        </default>
      </default>
      <default class="rangefinder">
        <site type="sphere" size="0.006" rgba="1 0.2 0.2 1" group="2"/>
      </default>
      <!-- Wheel angular velocity servo [rad/s]; kv in N m s / rad. -->
      <velocity kv="0.3" ctrlrange="-45 45" forcerange="-1 1"/>
    </default>
  </default>

  <worldbody>
    <body name="chassis" childclass="compact">
      <inertial pos="0 0 0.035" mass="0.5" diaginertia="0.0012 0.0012 0.002"/>
      <geom name="chassis" class="collision" type="cylinder" size="0.1 0.02" pos="0 0 0.035"
        mass="0" rgba="0.2 0.45 0.8 1"/>
      <geom name="chassis_visual" class="visual" type="cylinder" size="0.1 0.02"
        pos="0 0 0.035" rgba="0.2 0.45 0.8 1"/>
      <geom name="nose" class="visual" type="box" size="0.02 0.01 0.002" pos="0.07 0 0.057"
        rgba="1 1 1 1"/>
      <geom name="caster_front" class="caster" pos="0.075 0 0.008"/>
      <geom name="caster_back" class="caster" pos="-0.075 0 0.008"/>

      <site name="range_m70" class="rangefinder" pos="0.03420 -0.09397 0.04" zaxis="0.342020 -0.939693 0"/>
      <site name="range_m50" class="rangefinder" pos="0.06428 -0.07660 0.04" zaxis="0.642788 -0.766044 0"/>
      <site name="range_m30" class="rangefinder" pos="0.08660 -0.05000 0.04" zaxis="0.866025 -0.500000 0"/>
      <site name="range_m10" class="rangefinder" pos="0.09848 -0.01736 0.04" zaxis="0.984808 -0.173648 0"/>
      <site name="range_p10" class="rangefinder" pos="0.09848 0.01736 0.04" zaxis="0.984808 0.173648 0"/>
      <site name="range_p30" class="rangefinder" pos="0.08660 0.05000 0.04" zaxis="0.866025 0.500000 0"/>
      <site name="range_p50" class="rangefinder" pos="0.06428 0.07660 0.04" zaxis="0.642788 0.766044 0"/>
      <site name="range_p70" class="rangefinder" pos="0.03420 0.09397 0.04" zaxis="0.342020 0.939693 0"/>

      <body name="left_wheel" pos="0 0.06 0.02">
        <joint name="left_wheel" type="hinge" axis="0 1 0"/>
        <geom name="left_wheel" class="wheel"/>
        <geom name="left_wheel_visual" class="wheel_visual"/>
      </body>
      <body name="right_wheel" pos="0 -0.06 0.02">
        <joint name="right_wheel" type="hinge" axis="0 1 0"/>
        <geom name="right_wheel" class="wheel"/>
        <geom name="right_wheel_visual" class="wheel_visual"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left_wheel" joint="left_wheel" class="compact"/>
    <velocity name="right_wheel" joint="right_wheel" class="compact"/>
  </actuator>

  <sensor>
    <!-- Order -70 .. +70 degrees; the two central rays are 1.25x longer. -->
    <rangefinder name="range_m70" site="range_m70" cutoff="0.6"/>
    <rangefinder name="range_m50" site="range_m50" cutoff="0.6"/>
    <rangefinder name="range_m30" site="range_m30" cutoff="0.6"/>
    <rangefinder name="range_m10" site="range_m10" cutoff="0.75"/>
    <rangefinder name="range_p10" site="range_p10" cutoff="0.75"/>
    <rangefinder name="range_p30" site="range_p30" cutoff="0.6"/>
    <rangefinder name="range_p50" site="range_p50" cutoff="0.6"/>
    <rangefinder name="range_p70" site="range_p70" cutoff="0.6"/>
  </sensor>
</mujoco>
