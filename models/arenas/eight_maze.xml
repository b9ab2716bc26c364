<!--
  The figure-eight ("8") maze of the implicit-to-explicit study, 1 model unit = 1 m
  (the paper's 1 unit = 1 cm): outer box 3 m x 5 m, two 1 m x 1 m blocks, 1 m corridors.

  Groups: 0 floor, 1 maze walls (collide with the robot, seen by rangefinders),
  4 tutor walls (rgba alpha 0: rangefinders skip them; contype/conaffinity 0: they
  collide with nothing). The tutor sees the tutor walls through its own 2D ray casts
  (robotmaze/maze.py reads their pose from this file). Zone sites (group 5) name the
  stem (the cue zone), the two loops and the two intersections.
  The robot is attached by the task at the site "start" with a free joint.
-->
<mujoco model="eight_maze">
  <!--
    No angle-dependent attribute here (rotations are quaternions), so the task can adopt
    the attached robot's <compiler> settings, whatever its angle unit.
  -->
  <compiler autolimits="true"/>
  <option timestep="0.005" integrator="implicitfast"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512"
      rgb1="0.85 0.85 0.82" rgb2="0.78 0.78 0.75"/>
    <material name="floor" texture="grid" texrepeat="6 10" texuniform="false"/>
    <material name="wall" rgba="0.45 0.47 0.52 1"/>
  </asset>

  <default>
    <default class="maze">
      <default class="wall">
        <!-- 0.3 m tall: any sensor mounted below about 0.25 m sees the walls. -->
        <geom type="box" group="1" material="wall" friction="0.6 0.005 0.0001"/>
      </default>
      <default class="tutor_wall">
        <geom type="box" group="4" contype="0" conaffinity="0" rgba="1 0.5 0 0"
          size="0.559017 0.005 0.15"/>
      </default>
      <default class="zone">
        <site type="box" group="5" rgba="1 0.9 0.2 0.15"/>
      </default>
    </default>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="2 3 0.1" pos="1.5 2.5 0" material="floor"
      group="0"/>

    <!-- Outer box: inner faces on x = 0, x = 3, y = 0, y = 5. -->
    <geom name="wall_south" class="wall" pos="1.5 -0.05 0.15" size="1.6 0.05 0.15"/>
    <geom name="wall_north" class="wall" pos="1.5 5.05 0.15" size="1.6 0.05 0.15"/>
    <geom name="wall_west" class="wall" pos="-0.05 2.5 0.15" size="0.05 2.5 0.15"/>
    <geom name="wall_east" class="wall" pos="3.05 2.5 0.15" size="0.05 2.5 0.15"/>
    <!-- The two blocks the loops run around: [1, 2] x [1, 2] and [1, 2] x [3, 4]. -->
    <geom name="block_bottom" class="wall" pos="1.5 1.5 0.15" size="0.5 0.5 0.15"/>
    <geom name="block_top" class="wall" pos="1.5 3.5 0.15" size="0.5 0.5 0.15"/>

    <!--
      Tutor walls: diagonal segments across the intersections, centre +- half-length
      along the geom's x axis (rotated by +-26.565 degrees about z). Left ones close the straight path through the left
      intersection (on while in the bottom / top loop), right ones close the branch
      not to be taken next.
    -->
    <geom name="tutor_left_up" class="tutor_wall" pos="0.5 2.75 0.15" quat="0.973249 0 0 0.229753"/>
    <geom name="tutor_left_down" class="tutor_wall" pos="0.5 2.25 0.15" quat="0.973249 0 0 -0.229753"/>
    <geom name="tutor_right_down" class="tutor_wall" pos="2.5 2.25 0.15" quat="0.973249 0 0 0.229753"/>
    <geom name="tutor_right_up" class="tutor_wall" pos="2.5 2.75 0.15" quat="0.973249 0 0 -0.229753"/>

    <!-- Zones (box sites, footprint = pos +- size). -->
    <site name="stem" class="zone" pos="1.5 2.5 0.001" size="0.5 0.5 0.001"/>
    <site name="top_loop" class="zone" pos="1.5 4 0.001" size="1.5 1 0.001" rgba="0.2 0.4 1 0.08"/>
    <site name="bottom_loop" class="zone" pos="1.5 1 0.001" size="1.5 1 0.001"
      rgba="1 0.5 0.1 0.08"/>
    <site name="left_intersection" class="zone" pos="0.5 2.5 0.001" size="0.5 0.5 0.001"
      rgba="0.5 0.5 0.5 0.05"/>
    <site name="right_intersection" class="zone" pos="2.5 2.5 0.001" size="0.5 0.5 0.001"
      rgba="0.5 0.5 0.5 0.05"/>

    <!-- Where the robot starts: centre of the stem, heading +x. -->
    <site name="start" pos="1.5 2.5 0" size="0.01" group="5"/>
  </worldbody>
</mujoco>
