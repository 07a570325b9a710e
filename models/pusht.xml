<!--
  Push-T for olx (MuJoCo 2.2.2), written for this project from the numbers in
  research/experts_tasks.md §2–3 (ManiSkill Planar-PushT-v1 geometry, Drake-like layout for PushT-D).

  World frame: table top at z = 0, x/y in meters. The pusher is a cylinder (radius 0.012 m) that moves in
  the plane on two slide joints whose positions are the pusher's world x and y; two general actuators
  servo them to a target (PD: force = kp (target - q) - kv qdot, capped at 40 N). The T block is a free
  body built from two boxes (bar 0.20 x 0.05, stem 0.05 x 0.15, 0.04 thick, 0.1 kg, friction 0.5); its
  frame follows ManiSkill: bar centre at y = -0.0375, stem centre at y = +0.0625 (the true area centroid
  is 5.4 mm further along +y; MuJoCo computes the inertia from the geoms). The goal T is a visual-only
  mocap body that the task places at reset.

  Collision bits: table (1,1), T (3,3), pusher (2,2): the pusher touches the T only, never the table.
  10 Hz control = 20 physics steps of 5 ms.
-->
<mujoco model="pusht">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" gravity="0 0 -9.81"/>
  <size nconmax="100" njmax="400"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="1024" offsamples="0"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.4 0.4 0.4" specular="0.1 0.1 0.1"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.92 0.92 0.92" rgb2="0.85 0.85 0.85"
             width="256" height="256"/>
    <material name="table" texture="grid" texrepeat="8 8" reflectance="0"/>
    <material name="tee" rgba="0.85 0.35 0.25 1"/>
    <material name="goal" rgba="0.2 0.8 0.3 0.5"/>
    <material name="pusher" rgba="0.2 0.3 0.85 1"/>
  </asset>

  <worldbody>
    <light name="top" pos="-0.1 0.05 1.5" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="table" type="plane" size="0.8 0.7 0.01" pos="-0.1 0.05 0" material="table"
          friction="0.5 0.005 0.0001" contype="1" conaffinity="1"/>

    <!-- Static cameras: top-down view of the workspace, and the ManiSkill-like front view
         (eye (0.3, 0, 0.6) looking at (-0.1, 0, 0.1), vertical field of view 90 degrees). -->
    <camera name="overhead" pos="-0.12 0.05 0.85" xyaxes="0 -1 0 1 0 0" fovy="50"/>
    <camera name="front" pos="0.3 0 0.6" xyaxes="0 1 0 -0.5 0 0.4" fovy="90"/>

    <body name="pusher" pos="0 0 0">
      <joint name="pusher_x" type="slide" axis="1 0 0" range="-0.65 0.45" damping="0"/>
      <joint name="pusher_y" type="slide" axis="0 1 0" range="-0.55 0.6" damping="0"/>
      <inertial pos="0 0 0.05" mass="1.0" diaginertia="0.001 0.001 0.001"/>
      <!-- The contact part spans z in [0.004, 0.024]: it pushes the T low, below its mid-height. -->
      <geom name="pusher_tip" type="cylinder" size="0.012 0.01" pos="0 0 0.014" material="pusher"
            friction="0.5 0.005 0.0001" contype="2" conaffinity="2" mass="0"/>
      <geom name="pusher_rod" type="cylinder" size="0.008 0.06" pos="0 0 0.084" material="pusher"
            contype="0" conaffinity="0" group="1" mass="0"/>
      <site name="pusher_tip" pos="0 0 0.014" size="0.004"/>
      <!-- Pusher-mounted camera 0.16 m up and 6 cm behind the tip, looking straight down. -->
      <camera name="wrist" pos="-0.06 0 0.16" xyaxes="0 -1 0 1 0 0" fovy="80"/>
    </body>

    <!-- The MJCF default pose of the T is off the goal, so a render of the bare model (before
         any reset, e.g. examples/render_scene) shows both; every reset places the T anyway. -->
    <body name="tee" pos="0 0.1 0.0201">
      <freejoint name="tee"/>
      <geom name="tee_bar" type="box" size="0.1 0.025 0.02" pos="0 -0.0375 0" material="tee"
            mass="0.0571428571" friction="0.5 0.005 0.0001" contype="3" conaffinity="3"/>
      <geom name="tee_stem" type="box" size="0.025 0.075 0.02" pos="0 0.0625 0" material="tee"
            mass="0.0428571429" friction="0.5 0.005 0.0001" contype="3" conaffinity="3"/>
      <site name="tee" pos="0 0 0" size="0.004"/>
    </body>

    <!-- Goal marker, visual only (no collision; a mocap body, so its mass is irrelevant): a
         1 mm thick, semi-transparent green T whose underside sits 0.5 mm above the table top,
         so it does not z-fight with the plane; the task places the mocap body at z = 0. -->
    <body name="goal" mocap="true" pos="-0.156 -0.1 0">
      <geom name="goal_bar" type="box" size="0.1 0.025 0.0005" pos="0 -0.0375 0.001"
            material="goal" contype="0" conaffinity="0"/>
      <geom name="goal_stem" type="box" size="0.025 0.075 0.0005" pos="0 0.0625 0.001"
            material="goal" contype="0" conaffinity="0"/>
    </body>
  </worldbody>

  <actuator>
    <general name="pusher_x" joint="pusher_x" ctrlrange="-0.65 0.45" forcerange="-40 40"
             gainprm="4000" biastype="affine" biasprm="0 -4000 -126"/>
    <general name="pusher_y" joint="pusher_y" ctrlrange="-0.55 0.6" forcerange="-40 40"
             gainprm="4000" biastype="affine" biasprm="0 -4000 -126"/>
  </actuator>
</mujoco>
