<!--
  Reference differential-drive robot of robotmaze: a 0.1 m radius disc (the paper's
  body radius of 10 units), two driven wheels inside its footprint, two frictionless
  casters, and 8 rangefinders on its rim at -70 .. +70 degrees.
  Frame: z = 0 is the floor, +x is forward. No free joint: the arena adds it.
  The robot contract is in README.md beside this file.
-->
<mujoco model="reference">
  <compiler angle="degree" autolimits="true"/>

  <default>
    <default class="reference">
      <joint damping="0.001" armature="0.002"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0"/>
        <default class="wheel_visual">
          <geom type="cylinder" size="0.03 0.01" zaxis="0 1 0" rgba="0.1 0.1 0.1 1"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3"/>
        <default class="wheel">
          <!--
            Rubber tyre. The contact shape is a sphere of the wheel's radius: one smooth
            contact point with the floor (a cylinder's edge contacts make it chatter).
          -->
          <geom type="sphere" size="0.03" mass="0.05" friction="1.0 0.005 0.0001"
            rgba="0.1 0.1 0.1 1"/>
        </default>
        <default class="caster">
          <!-- condim 1 with priority over the floor: a frictionless ball, a passive caster. -->
          <geom type="sphere" size="0.01" condim="1" priority="1" mass="0.01"
            rgba="0.6 0.6 0.6 1"/>
        </default>
      </default>
      <default class="rangefinder">
        <site type="sphere" size="0.006" rgba="1 0.2 0.2 1" group="2"/>
      </default>
      <!-- Wheel angular velocity servo [rad/s]; kv in N m s / rad. -->
      <velocity kv="0.5" ctrlrange="-30 30" forcerange="-2 2"/>
    </default>
  </default>

  <worldbody>
    <body name="chassis" childclass="reference">
      <inertial pos="0 0 0.055" mass="1.0" diaginertia="0.0030 0.0030 0.0050"/>
      <geom name="chassis" class="collision" type="cylinder" size="0.1 0.035" pos="0 0 0.06"
        mass="0" rgba="0.2 0.45 0.8 1"/>
      <geom name="chassis_visual" class="visual" type="cylinder" size="0.1 0.035"
        pos="0 0 0.06" rgba="0.2 0.45 0.8 1"/>
      <geom name="nose" class="visual" type="box" size="0.02 0.01 0.002" pos="0.07 0 0.097"
        rgba="1 1 1 1"/>
      <geom name="caster_front" class="caster" pos="0.07 0 0.01"/>
      <geom name="caster_back" class="caster" pos="-0.07 0 0.01"/>

      <site name="range_m70" class="rangefinder" pos="0.03420 -0.09397 0.08" zaxis="0.342020 -0.939693 0"/>
      <site name="range_m50" class="rangefinder" pos="0.06428 -0.07660 0.08" zaxis="0.642788 -0.766044 0"/>
      <site name="range_m30" class="rangefinder" pos="0.08660 -0.05000 0.08" zaxis="0.866025 -0.500000 0"/>
      <site name="range_m10" class="rangefinder" pos="0.09848 -0.01736 0.08" zaxis="0.984808 -0.173648 0"/>
      <site name="range_p10" class="rangefinder" pos="0.09848 0.01736 0.08" zaxis="0.984808 0.173648 0"/>
      <site name="range_p30" class="rangefinder" pos="0.08660 0.05000 0.08" zaxis="0.866025 0.500000 0"/>
      <site name="range_p50" class="rangefinder" pos="0.06428 0.07660 0.08" zaxis="0.642788 0.766044 0"/>
      <site name="range_p70" class="rangefinder" pos="0.03420 0.09397 0.08" zaxis="0.342020 0.939693 0"/>

      <body name="left_wheel" pos="0 0.08 0.03">
        <joint name="left_wheel" type="hinge" axis="0 1 0"/>
        <geom name="left_wheel" class="wheel"/>
        <geom name="left_wheel_visual" class="wheel_visual"/>
      </body>
      <body name="right_wheel" pos="0 -0.08 0.03">
        <joint name="right_wheel" type="hinge" axis="0 1 0"/>
        <geom name="right_wheel" class="wheel"/>
        <geom name="right_wheel_visual" class="wheel_visual"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left_wheel" joint="left_wheel" class="reference"/>
    <velocity name="right_wheel" joint="right_wheel" class="reference"/>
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
