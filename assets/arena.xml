<!--
  The world: a closed 1 m x 1 m arena divided by inner walls into rooms so that
  no lamp is visible from everywhere, with three food lamps. It includes the
  robot (khepera.xml); the robot file describes only the robot.

  Geom groups: 0 = floor and walls, 1 = lamps, 2 and 3 = the robot's visual and
  collision geoms. Light-occlusion rays see groups 0 and 1 only. Lamps are named
  lamp0, lamp1, ...; each has a solid cylinder geom (the robot bumps into it) and a
  light (the food's glow), whose position, intensity (diffuse), attenuation and
  state (active: the task switches it off when the lamp empties, and a lamp set
  active="false" here never feeds) the light proxy reads. The robot's shell has
  friction priority, so walls and lamps give no friction of their own. emorl adds
  one contact sensor per wall and lamp (the chassis touching it) when it loads this
  file, so that every reading is a sensor.
-->
<mujoco model="emorl arena">
  <include file="khepera.xml"/>

  <!-- impratio 10: frictional constraints ten times stiffer than normal ones, so that a wheel
       pressed against a wall by a stalled body does not creep (its encoder reads < 0.05 of
       the command; 0.13-0.21 at the default 1). MuJoCo Warp has impratio but no noslip. -->
  <option timestep="0.002" integrator="implicitfast" impratio="10"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
  </visual>

  <default>
    <default class="wall">
      <geom type="box" group="0" rgba="0.75 0.7 0.6 1"/>
    </default>
    <default class="lamp">
      <geom type="cylinder" size="0.017 0.03" pos="0 0 0.03" group="1"
            rgba="1 0.85 0.3 1"/>
      <!-- intensity = diffuse; attenuation = constant, linear (1/m), quadratic (1/m^2). -->
      <light pos="0 0 0.0145" diffuse="1 1 1" attenuation="1 0 40" castshadow="false"
             directional="false"/>
    </default>
  </default>

  <asset>
    <texture name="floor" type="2d" builtin="checker" rgb1="0.32 0.32 0.34"
             rgb2="0.28 0.28 0.3" width="256" height="256"/>
    <material name="floor" texture="floor" texrepeat="10 10"/>
  </asset>

  <worldbody>
    <light name="sky" pos="0 0 2" dir="0 0 -1" diffuse="0.6 0.6 0.6" directional="true"/>
    <geom name="floor" type="plane" size="0.6 0.6 0.01" material="floor" group="0"
          friction="1.0"/>

    <!-- Outer walls: 1000 mm x 1000 mm inside, 50 mm tall (IR sensors sit at 14.5 mm). -->
    <geom name="wall_north" class="wall" pos="0 0.51 0.025" size="0.52 0.01 0.025"/>
    <geom name="wall_south" class="wall" pos="0 -0.51 0.025" size="0.52 0.01 0.025"/>
    <geom name="wall_east" class="wall" pos="0.51 0 0.025" size="0.01 0.5 0.025"/>
    <geom name="wall_west" class="wall" pos="-0.51 0 0.025" size="0.01 0.5 0.025"/>

    <!-- Inner walls: each lamp sits in its own room. -->
    <geom name="wall_a" class="wall" pos="-0.25 0.1 0.025" size="0.25 0.01 0.025"/>
    <geom name="wall_b" class="wall" pos="0.1 -0.275 0.025" size="0.01 0.225 0.025"/>
    <geom name="wall_c" class="wall" pos="0.275 0.15 0.025" size="0.225 0.01 0.025"/>

    <body name="lamp0" pos="-0.3 0.3 0" childclass="lamp">
      <geom name="lamp0"/>
      <light name="lamp0"/>
    </body>
    <body name="lamp1" pos="0.3 -0.3 0" childclass="lamp">
      <geom name="lamp1"/>
      <light name="lamp1"/>
    </body>
    <body name="lamp2" pos="0.3 0.35 0" childclass="lamp">
      <geom name="lamp2"/>
      <light name="lamp2"/>
    </body>
  </worldbody>
</mujoco>
