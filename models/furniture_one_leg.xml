<!--
  FurnitureSimOneLeg for olx (MuJoCo 2.2.2): screw one leg of the FurnitureBench square table into
  a corner hole of the table top, after pushing the top into a U-shaped fixture. Written for this
  project after FurnitureBench's `one_leg` task (research notes §1); primitives only, no meshes.

  Frames: world = robot base frame, x forward, z up; the table surface is the plane z = 0 and the
  Panda's link0 stands on it at the origin. (FurnitureBench's robot base sits 1.5 cm above its
  table surface; here the base is on the surface, so every height of the original is 1.5 cm
  higher here relative to the robot. Horizontal coordinates are the original's robot frame.)

  Table top ("plate", free body, 151 g): 0.1625 x 0.1625 x 0.03125, body frame at its centre, local
  z up. Four holes on the diagonals at (+-0.05625, +-0.05625): square openings of half width 0.011,
  27.25 mm deep (a 4 mm solid bottom layer). Collision:
  - the bottom layer and the nine boxes of the upper layer around the openings have contype 2: they
    touch the table and the leg (conaffinity 3) but neither the robot nor the fixture, so no
    box-box pair ever forms (2.2.2's box-box collision returns spurious deep contacts between
    coplanar faces);
  - two rows of edge capsules ("bumpers", radius 0.007) give the plate its sides toward the fixture and
    the gripper (capsule-capsule and capsule-box contacts are exact).
  Sites hole_pp, hole_mp, hole_mm, hole_pm mark the hole axes on the top surface.

  Leg (free body, 23 g): body 0.03 x 0.03 x 0.0625 as four overlapping vertical corner capsules
  (radius 0.0075 at +-0.0075: a rounded square of side 0.03 whose flat 15 mm faces the 17 mm finger
  pads span), their lower ends 3 mm short of the body's bottom, where four feet (spheres of radius
  0.003 at +-0.012, outside the hole openings) make the flat bottom the leg stands on when flush;
  stud 25 mm long below it as a capsule of radius 0.01 (1 mm clearance in the openings). Body frame at the centre of the square body, local z = the leg's axis toward
  its top; the stud tip is at local z = -0.05625 (site leg_tip). Assembled, the leg frame equals
  the plate frame shifted by (hole x, hole y, 0.046875): the body sits flush on the plate.
  The leg's contacts are stiff (solref 0.004, solmix 100 so they set the pair's parameters): with
  MuJoCo's default 0.02 s time constant the 13 N grip sank the pads 3 mm into this light part and
  it slowly rolled out of the grasp.
  The free joint has a small damping (0.01 N·m·s/rad): the thread friction that keeps a leg in
  its hole from screwing itself down under its weight (the screw coupling itself is applied by
  olx_tasks::furniture, see there).

  Fixture (static): FurnitureBench's obstacle_front (0.35 x 0.02 x 0.03) and two obstacle_side
  (0.02 x 0.17 x 0.03), drawn as boxes, colliding through horizontal capsules of radius 0.01 whose
  inner faces are the boxes' (front x = 0.6715, sides y = +-0.165): the seated plate's centre is
  at (0.59025, 0.08375) and its hole_pp at (0.6465, 0.14).

  Physics: timestep 1 ms (50 per 0.05 s control step), implicit integrator, elliptic friction cones
  with impratio 10 (a squeezed part does not creep out of the grasp).
-->
<mujoco model="furniture_one_leg">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicit" gravity="0 0 -9.81" cone="elliptic"
          impratio="10"/>
  <size nconmax="300" njmax="1500"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="1024" offsamples="0"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.82 0.78" rgb2="0.8 0.77 0.73"
             width="256" height="256"/>
    <material name="table" texture="grid" texrepeat="6 6" reflectance="0"/>
    <material name="fixture" rgba="0.3 0.32 0.36 1"/>
    <material name="wood" rgba="0.78 0.62 0.42 1"/>
    <material name="leg" rgba="0.7 0.52 0.33 1"/>
    <material name="stud" rgba="0.6 0.6 0.62 1"/>
  </asset>

  <default>
    <default class="plate_box">
      <geom type="box" density="0" contype="2" conaffinity="2" condim="3" friction="0.3 0.005 0.0001"
            material="wood"/>
    </default>
    <default class="plate_bumper">
      <geom type="capsule" size="0.007" density="0" contype="1" conaffinity="1" condim="3"
            friction="0.3 0.005 0.0001" material="wood"/>
    </default>
    <default class="leg_part">
      <geom type="capsule" density="0" contype="1" conaffinity="3" condim="3"
            friction="1 0.005 0.0001" solref="0.004 1" solimp="0.95 0.99 0.001" solmix="100"
            material="leg"/>
    </default>
    <default class="fixture">
      <geom type="capsule" size="0.01" contype="1" conaffinity="1" condim="3"
            friction="0.3 0.005 0.0001" material="fixture" rgba="0 0 0 0"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" density="0"/>
    </default>
  </default>

  <include file="panda_robot.xml"/>

  <worldbody>
    <light name="top" pos="0.4 0 2" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="table" type="plane" pos="0.3 0 0" size="0.65 0.4 0.01" material="table"
          contype="1" conaffinity="3" friction="0.3 0.005 0.0001"/>
    <geom name="table_slab" class="visual" type="box" pos="0.3 0 -0.015" size="0.65 0.4 0.0149"
          rgba="0.55 0.45 0.35 1"/>

    <!-- FurnitureBench's front camera (world (0.90, 0, 0.65) looking toward (-1, 0, 0.3)):
         robot frame (1.2, 0, 0.235) here, pitched 10.4 deg down; 69.4 deg horizontal field at
         16:9 = 42.5 deg vertical. -->
    <camera name="front" pos="1.2 0 0.235" fovy="42.5" xyaxes="0 1 0 -0.1811 0 0.9834"/>

    <!-- U-shaped fixture. -->
    <body name="fixture">
      <geom name="obstacle_front_v" class="visual" type="box" pos="0.6815 0 0.015"
            size="0.01 0.175 0.015" material="fixture"/>
      <geom name="obstacle_left_v" class="visual" type="box" pos="0.6065 0.175 0.015"
            size="0.085 0.01 0.015" material="fixture"/>
      <geom name="obstacle_right_v" class="visual" type="box" pos="0.6065 -0.175 0.015"
            size="0.085 0.01 0.015" material="fixture"/>
      <geom name="obstacle_front" class="fixture" fromto="0.6815 -0.175 0.015 0.6815 0.175 0.015"/>
      <geom name="obstacle_left" class="fixture" fromto="0.5315 0.175 0.015 0.6815 0.175 0.015"/>
      <geom name="obstacle_right" class="fixture" fromto="0.5315 -0.175 0.015 0.6815 -0.175 0.015"/>
    </body>

    <body name="plate" pos="0.5415 0 0.015625">
      <freejoint name="plate"/>
      <inertial pos="0 0 0" mass="0.151" diaginertia="3.445e-4 3.445e-4 6.645e-4"/>
      <!-- Bottom layer (z -0.015625 .. -0.011625). -->
      <geom name="plate_bottom" class="plate_box" pos="0 0 -0.013625" size="0.08125 0.08125 0.002"/>
      <!-- Upper layer (z -0.011625 .. 0.015625, centre 0.002, half 0.013625) around the four
           openings x, y in +-[0.04525, 0.06725]. -->
      <geom name="plate_centre" class="plate_box" pos="0 0 0.002" size="0.04525 0.08125 0.013625"/>
      <geom name="plate_mid_p" class="plate_box" pos="0.05625 0 0.002" size="0.011 0.04525 0.013625"/>
      <geom name="plate_mid_m" class="plate_box" pos="-0.05625 0 0.002" size="0.011 0.04525 0.013625"/>
      <geom name="plate_end_pp" class="plate_box" pos="0.05625 0.07425 0.002" size="0.011 0.007 0.013625"/>
      <geom name="plate_end_pm" class="plate_box" pos="0.05625 -0.07425 0.002" size="0.011 0.007 0.013625"/>
      <geom name="plate_end_mp" class="plate_box" pos="-0.05625 0.07425 0.002" size="0.011 0.007 0.013625"/>
      <geom name="plate_end_mm" class="plate_box" pos="-0.05625 -0.07425 0.002" size="0.011 0.007 0.013625"/>
      <geom name="plate_outer_p" class="plate_box" pos="0.07425 0 0.002" size="0.007 0.08125 0.013625"/>
      <geom name="plate_outer_m" class="plate_box" pos="-0.07425 0 0.002" size="0.007 0.08125 0.013625"/>
      <!-- Bumpers: two rows of capsules (radius 0.007, at z +-0.0085) along the four sides,
           outer faces at +-0.08125, clear of the openings (edge 0.06725). -->
      <geom name="bumper_xp_t" class="plate_bumper" fromto="0.07425 -0.07425 0.0085 0.07425 0.07425 0.0085"/>
      <geom name="bumper_xm_t" class="plate_bumper" fromto="-0.07425 -0.07425 0.0085 -0.07425 0.07425 0.0085"/>
      <geom name="bumper_yp_t" class="plate_bumper" fromto="-0.07425 0.07425 0.0085 0.07425 0.07425 0.0085"/>
      <geom name="bumper_ym_t" class="plate_bumper" fromto="-0.07425 -0.07425 0.0085 0.07425 -0.07425 0.0085"/>
      <geom name="bumper_xp_b" class="plate_bumper" fromto="0.07425 -0.07425 -0.0085 0.07425 0.07425 -0.0085"/>
      <geom name="bumper_xm_b" class="plate_bumper" fromto="-0.07425 -0.07425 -0.0085 -0.07425 0.07425 -0.0085"/>
      <geom name="bumper_yp_b" class="plate_bumper" fromto="-0.07425 0.07425 -0.0085 0.07425 0.07425 -0.0085"/>
      <geom name="bumper_ym_b" class="plate_bumper" fromto="-0.07425 -0.07425 -0.0085 0.07425 -0.07425 -0.0085"/>
      <site name="hole_pp" pos="0.05625 0.05625 0.015625" size="0.003" rgba="1 0 0 1" group="4"/>
      <site name="hole_mp" pos="-0.05625 0.05625 0.015625" size="0.003" rgba="1 0 0 1" group="4"/>
      <site name="hole_mm" pos="-0.05625 -0.05625 0.015625" size="0.003" rgba="1 0 0 1" group="4"/>
      <site name="hole_pm" pos="0.05625 -0.05625 0.015625" size="0.003" rgba="1 0 0 1" group="4"/>
    </body>

    <!-- The leg lying on its side, its axis along +x (stud toward the robot). -->
    <body name="leg" pos="0.3715 0.2 0.015" quat="0.70710678 0 0.70710678 0">
      <joint name="leg" type="free" damping="0.01"/>
      <inertial pos="0 0 -0.004" mass="0.023" diaginertia="9.2e-6 9.2e-6 3.45e-6"/>
      <geom name="leg_c0" class="leg_part" size="0.0075" fromto="0.0075 0.0075 -0.0207 0.0075 0.0075 0.02375"/>
      <geom name="leg_c1" class="leg_part" size="0.0075" fromto="-0.0075 0.0075 -0.0207 -0.0075 0.0075 0.02375"/>
      <geom name="leg_c2" class="leg_part" size="0.0075" fromto="-0.0075 -0.0075 -0.0207 -0.0075 -0.0075 0.02375"/>
      <geom name="leg_c3" class="leg_part" size="0.0075" fromto="0.0075 -0.0075 -0.0207 0.0075 -0.0075 0.02375"/>
      <geom name="leg_foot0" class="leg_part" type="sphere" size="0.003" pos="0.012 0.012 -0.02825"/>
      <geom name="leg_foot1" class="leg_part" type="sphere" size="0.003" pos="-0.012 0.012 -0.02825"/>
      <geom name="leg_foot2" class="leg_part" type="sphere" size="0.003" pos="-0.012 -0.012 -0.02825"/>
      <geom name="leg_foot3" class="leg_part" type="sphere" size="0.003" pos="0.012 -0.012 -0.02825"/>
      <geom name="stud" class="leg_part" size="0.01" fromto="0 0 -0.035 0 0 -0.04625" material="stud"/>
      <geom name="leg_body_v" class="visual" type="box" size="0.0145 0.0145 0.031" material="leg"/>
      <site name="leg_tip" pos="0 0 -0.05625" size="0.003" rgba="0 0 1 1" group="4"/>
    </body>
  </worldbody>

  <keyframe>
    <!-- FurnitureBench's reset joints, fingers at 0.0325 each (its open width 0.065); plate and
         leg at their unrandomized reset poses. -->
    <key name="reset"
         qpos="-0.02630888 0.3758795 0.12485036 -2.1383357 -0.09431414 2.49649072 0.01921718 0.0325 0.0325
               0.5415 0 0.015625 1 0 0 0
               0.3715 0.2 0.015 0.70710678 0 0.70710678 0"/>
  </keyframe>
</mujoco>
