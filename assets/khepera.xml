<!--
  Khepera I, the robot only (the scene includes it: see arena.xml).

  Units: SI (m, kg, s). docs/khepera.md gives the source of each number and the
  fidelity it reaches (emorl fidelity). Every tunable number of
  the body lives here; emorl reads the <custom> tables and noise levels from the
  compiled model, so tuning the robot means editing this file and nothing else.

  Frame: x forward, y left, z up; the body frame sits on the wheel axle, one
  wheel radius (7.5 mm) above the floor.
-->
<mujoco model="khepera">
  <compiler angle="degree" autolimits="true"/>

  <default>
    <default class="khepera">
      <!-- Each part states its shape once; its nested classes give the two roles, Menagerie
           style: visual geoms (group 2) are drawn and never collide or weigh, collision geoms
           (group 3) collide and carry the mass. emorl.world.khepera names the groups; light
           occlusion rays see only the walls and floor (0) and the lamps (1). -->
      <default class="chassis">
        <geom type="cylinder" size="0.0275 0.015" pos="0 0 0.0105"/>
        <default class="chassis_visual">
          <geom group="2" contype="0" conaffinity="0" mass="0" rgba="0.15 0.45 0.2 1"/>
        </default>
        <default class="chassis_collision">
          <!-- priority 1: the shell's own friction governs its contacts with walls and lamps
               (MuJoCo takes the larger of two frictions unless one geom has priority). -->
          <geom group="3" mass="0.058" friction="0.3" priority="1"/>
        </default>
      </default>
      <default class="wheel">
        <!-- Rubber tyres: high friction, on a narrow (1 mm) contact line: a wide tyre scrubs
             in a spin once friction is stiff (impratio in the scene). Armature keeps the tiny
             wheels stable. -->
        <geom type="cylinder" size="0.0075 0.0005" euler="90 0 0"/>
        <joint type="hinge" axis="0 1 0" armature="2e-6" damping="1e-7"/>
        <default class="wheel_visual">
          <geom group="2" contype="0" conaffinity="0" mass="0" rgba="0.1 0.1 0.1 1"/>
        </default>
        <default class="wheel_collision">
          <!-- Sliding friction only: at condim 3 MuJoCo ignores torsional and rolling. -->
          <geom group="3" mass="0.004" friction="1.0"/>
        </default>
      </default>
      <default class="caster">
        <geom type="sphere" size="0.003"/>
        <default class="caster_visual">
          <geom group="2" contype="0" conaffinity="0" mass="0" rgba="0.7 0.7 0.7 1"/>
        </default>
        <default class="caster_collision">
          <!-- Frictionless, non-dragging ball casters: condim 1 with priority 1 makes the
               caster's frictionless contact win over the floor's friction. -->
          <geom group="3" condim="1" priority="1" mass="0.001"/>
        </default>
      </default>
      <default class="sensor">
        <!-- Centre ray of an IR emitter/receiver; also the light sensor's axis. -->
        <site type="box" size="0.002 0.003 0.002" rgba="0.9 0.2 0.2 1" group="4"/>
      </default>
      <default class="ray">
        <!-- The rays of each IR sensor's aperture: emorl adds one site (irN_rayK) and one
             rangefinder per angle of `ir_ray_angles` when it loads the model. -->
        <site type="sphere" size="0.0005" rgba="0.9 0.5 0.5 0.5" group="5"/>
      </default>
      <default class="wheel_motor">
        <!-- Velocity servo in Khepera speed units: gear = wheel radius / 8 mm/s, so
             ctrl u gives a rim speed of 8 mm/s * u. kv sets the servo stiffness
             (about 10 ms time constant); forcerange caps the torque (gear * force
             = 3 mN m) so wheels slip on the floor and stall against a wall. -->
        <velocity gear="0.9375" kv="2.5e-4" ctrlrange="-10 10" forcerange="-0.0032 0.0032"/>
      </default>
    </default>
  </default>

  <custom>
    <!-- IR proximity: distance (m) from the sensor to the hit point -> counts (0..1023),
         piecewise linear, Khepera Simulator curve for a flat wall head on. -->
    <numeric name="ir_table_distance" data="0.0 0.020 0.030 0.040 0.050 0.060"/>
    <numeric name="ir_table_counts" data="1023 1023 770 280 40 0"/>
    <!-- The aperture: each sensor casts one ray per angle (deg from its axis, in the plane
         of the floor), out to +-50 deg: a field of view of about 100-120 deg (a Khepera
         course sheet gives "about 120"; wider rays of the side sensors would hit the wheels).
         A ray reads the table at its hit's distance along the sensor axis times its
         Lambertian factor, the cosine of its incidence over a head-on wall's (so a flat
         wall head on reads the table on every ray). -->
    <numeric name="ir_ray_angles" data="-50 -25 0 25 50"/>
    <!-- Weight of each ray in the reading (sum 1): a main lobe on the axis and weak side
         lobes, enough to see an object 10 mm off the rim at any bearing (>= 20 counts)
         while a wall at incidence phi reads cos(phi) of its head-on counts within 15 %. -->
    <numeric name="ir_ray_weights" data="0.025 0.015 0.92 0.015 0.025"/>
    <!-- Uniform multiplicative noise (+-10 %); readings below the floor are replaced by
         uniform noise 0..floor, as in the Khepera Simulator. -->
    <numeric name="ir_noise" data="0.10"/>
    <numeric name="ir_noise_floor" data="6"/>
    <!-- Ambient light, on axis: irradiance of a lamp (intensity / attenuation at distance d)
         -> counts, 500 = dark, 50 = brightest. The points are the Khepera II 50 W table at
         d = 900, 750, 550, 400, 200, 100, 75 mm (docs/reference/khepera.md) through the
         lamps' attenuation 1 + 40 d^2, and 50 at 20 mm (touching a lamp). -->
    <numeric name="light_table_irradiance"
             data="0.0 0.02994 0.04255 0.07634 0.13514 0.38462 0.71429 0.81633 0.98425"/>
    <numeric name="light_table_counts" data="500 450 425 400 375 250 100 75 50"/>
    <!-- The light sensor's field of view: a lamp at angle theta from the axis lowers the
         reading by cos(factor * theta) of its on-axis drop, and not at all beyond the
         half-angle (deg): the Khepera Simulator's cos(1.5 theta), cut at 60 deg. -->
    <numeric name="light_field_of_view" data="60 1.5"/>
    <!-- Uniform multiplicative noise on light counts (+-5 %). -->
    <numeric name="light_noise" data="0.05"/>
    <!-- Khepera Simulator light formula, for comparison runs: range (m), depth (counts),
         dark, bright (its field of view is light_field_of_view). -->
    <numeric name="light_simulator" data="0.25 450 500 50"/>
    <!-- Spacing (m) of the grid on which each lamp's shadows are cast once, by MuJoCo's ray
         casts in the plane of the light sensors; the proxy interpolates between its points. -->
    <numeric name="light_shadow_grid" data="0.002"/>
    <!-- Occlusion rays per grid point, spread across the lamp's disc: a lamp is an area
         source, so a wall's end casts a penumbra (soft shadows). -->
    <numeric name="light_shadow_rays" data="7"/>
  </custom>

  <worldbody>
    <body name="khepera" childclass="khepera" pos="0 0 0.0075">
      <freejoint name="root"/>
      <geom name="chassis" class="chassis_collision"/>
      <geom name="chassis_visual" class="chassis_visual"/>
      <!-- The bumper: a site around the chassis rim; its touch sensor sums the contact
           normal forces on the body (pain), not those of the casters on the floor. -->
      <site name="bumper" type="cylinder" size="0.0285 0.0155" pos="0 0 0.0105" group="5"
            rgba="1 1 0 0.1"/>
      <geom name="caster_front" class="caster_collision" pos="0.02 0 -0.0045"/>
      <geom name="caster_rear" class="caster_collision" pos="-0.02 0 -0.0045"/>
      <geom class="caster_visual" pos="0.02 0 -0.0045"/>
      <geom class="caster_visual" pos="-0.02 0 -0.0045"/>
      <body name="left_wheel" pos="0 0.0265 0">
        <joint name="left_wheel" class="wheel"/>
        <geom name="left_wheel" class="wheel_collision"/>
        <geom class="wheel_visual"/>
      </body>
      <body name="right_wheel" pos="0 -0.0265 0">
        <joint name="right_wheel" class="wheel"/>
        <geom name="right_wheel" class="wheel_collision"/>
        <geom class="wheel_visual"/>
      </body>
      <site name="ir0" class="sensor" pos="0.0095 0.0230 0.007" zaxis="0.0000 1.0000 0"/>
      <site name="ir1" class="sensor" pos="0.0180 0.0175 0.007" zaxis="0.7071 0.7071 0"/>
      <site name="ir2" class="sensor" pos="0.0245 0.0055 0.007" zaxis="1.0000 0.0000 0"/>
      <site name="ir3" class="sensor" pos="0.0245 -0.0055 0.007" zaxis="1.0000 0.0000 0"/>
      <site name="ir4" class="sensor" pos="0.0180 -0.0175 0.007" zaxis="0.7071 -0.7071 0"/>
      <site name="ir5" class="sensor" pos="0.0095 -0.0230 0.007" zaxis="0.0000 -1.0000 0"/>
      <site name="ir6" class="sensor" pos="-0.0230 -0.0095 0.007" zaxis="-1.0000 0.0000 0"/>
      <site name="ir7" class="sensor" pos="-0.0230 0.0095 0.007" zaxis="-1.0000 0.0000 0"/>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left" class="wheel_motor" joint="left_wheel"/>
    <velocity name="right" class="wheel_motor" joint="right_wheel"/>
  </actuator>

  <sensor>
    <touch name="bumper" site="bumper"/>
    <jointvel name="left_wheel" joint="left_wheel"/>
    <jointvel name="right_wheel" joint="right_wheel"/>
    <!-- Where the robot is and where each light sensor looks: MuJoCo has no light sensor,
         so the emitted-light proxy reads these frames (evaluated once per control step, in
         C, like every reading here). -->
    <framepos name="body_pos" objtype="xbody" objname="khepera"/>
    <framequat name="body_quat" objtype="xbody" objname="khepera"/>
    <framepos name="light0_pos" objtype="site" objname="ir0"/>
    <framezaxis name="light0_axis" objtype="site" objname="ir0"/>
    <framepos name="light1_pos" objtype="site" objname="ir1"/>
    <framezaxis name="light1_axis" objtype="site" objname="ir1"/>
    <framepos name="light2_pos" objtype="site" objname="ir2"/>
    <framezaxis name="light2_axis" objtype="site" objname="ir2"/>
    <framepos name="light3_pos" objtype="site" objname="ir3"/>
    <framezaxis name="light3_axis" objtype="site" objname="ir3"/>
    <framepos name="light4_pos" objtype="site" objname="ir4"/>
    <framezaxis name="light4_axis" objtype="site" objname="ir4"/>
    <framepos name="light5_pos" objtype="site" objname="ir5"/>
    <framezaxis name="light5_axis" objtype="site" objname="ir5"/>
    <framepos name="light6_pos" objtype="site" objname="ir6"/>
    <framezaxis name="light6_axis" objtype="site" objname="ir6"/>
    <framepos name="light7_pos" objtype="site" objname="ir7"/>
    <framezaxis name="light7_axis" objtype="site" objname="ir7"/>
  </sensor>

  <keyframe>
    <!-- At rest on the floor: the frame one wheel radius up, level, wheels at zero. Poses
         are this keyframe moved to (x, y) and turned to a heading. -->
    <key name="home" qpos="0 0 0.0075 1 0 0 0 0 0"/>
  </keyframe>
</mujoco>
