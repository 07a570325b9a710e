<!--
  GearInsertion for olx (MuJoCo 2.2.2): slide the large gear of a three-gear set onto its shaft.
  Written for this project after the IsaacLab gear-assembly task (Isaac-GearAssembly-Franka-IK-Rel)
  and the Factory gear geometry, scaled 1.5x as the authors' assets are (research notes §4);
  primitives only, no meshes.

  Frames: world = robot base frame, x forward, z up; the table top is the plane z = 0 and the
  Panda's link0 stands on it at the origin (as in IsaacLab, where the robot sits on the table).

  Gear base (static, "kinematic" in IsaacLab) at (0.5, 0, 0), yaw 90 deg, so its local x runs
  along world +y. Base plate 0.18 x 0.09 x 0.0075 (Factory 0.12 x 0.06 x 0.005, x1.5). Three
  shafts along the base's local x: small +0.076125, medium +0.030375, large -0.045375 (IsaacLab's
  gear offsets), radius 0.0075, tops 0.0375 above the base origin (plate top 0.0075 + 0.03).
  Each shaft is a capsule whose lower cap is buried in the plate: a cylinder with a rounded tip
  that acts as the lead-in chamfer (2.2.2's capsule-box contact is also exact and cheap, where a
  cylinder would go through libccd).

  Small and medium gears (radius 0.0165 and 0.028, 0.03 thick) are parked on their shafts as
  static bodies of the base (no teeth: their discs stay clear of the large gear, so tooth
  phasing never constrains the insertion).

  The large gear (free body, 80 g) uses IsaacLab's root convention: its body frame is where the
  base frame is when the gear is assembled, so the bore axis is at the gear's local
  (-0.045375, 0) and a seated gear has root = base origin. Its bottom face is 0.0075 above the
  root (the plate thickness): resting on the table the root is at z = -0.0075. Geometry, in the
  gear frame around the bore axis:
  - hub: a ring of 12 overlapping vertical capsules around the bore: the real hole, radius
    0.0085-0.0093 (shaft radius 0.0075 + 1 mm clearance), and an outer grip surface of radius
    0.0202-0.022 (the fingers close on it at a width of 0.043-0.044), from 1 mm above the
    bottom face to 0.04 above it;
  - disc: 0.012 thick, out to an apothem of 0.039 (corners at 0.0422), low enough that the
    open fingers pass above it when they reach the hub. It is drawn with 8 radial boxes that
    do not collide, and touches the table and the plate through 8 horizontal capsules under
    it (an octagon of apothem 0.033).
  Only capsules of the gear collide: MuJoCo 2.2.2's box-box collision returns spurious deep
  contacts between coplanar faces (a box disc resting on the plate was thrown up by them);
  capsule-box and capsule-plane contacts are exact.

  Physics: timestep 1/480 s (GearInsertion steps 16 of them per 30 Hz control step, see
  olx_tasks::gear), implicit integrator (joint damping of the arm), elliptic friction cones
  with impratio 10: with the default pyramidal cones a gear squeezed with 10 N per finger crept
  out of the grasp by a centimetre within seconds of carrying.
-->
<mujoco model="gear_insertion">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0020833333333333333" integrator="implicit" gravity="0 0 -9.81"
          cone="elliptic" impratio="10"/>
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
    <material name="base" rgba="0.35 0.37 0.42 1"/>
    <material name="shaft" rgba="0.75 0.75 0.78 1"/>
    <material name="small_gear" rgba="0.85 0.55 0.15 1"/>
    <material name="medium_gear" rgba="0.2 0.55 0.3 1"/>
    <material name="large_gear" rgba="0.2 0.35 0.8 1"/>
  </asset>

  <default>
    <default class="gear_part">
      <geom density="0" contype="1" conaffinity="1" condim="3" friction="1 0.005 0.0001"/>
      <default class="gear_hub">
        <geom type="capsule" size="0.00675" material="large_gear"/>
      </default>
      <default class="gear_foot">
        <geom type="capsule" size="0.004" material="large_gear"/>
      </default>
      <default class="gear_disc">
        <geom type="box" material="large_gear" contype="0" conaffinity="0"/>
      </default>
    </default>
  </default>

  <include file="panda_robot.xml"/>

  <worldbody>
    <light name="top" pos="0.4 0 2" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="table" type="plane" pos="0.35 0 0" size="0.6 0.7 0.01" material="table"
          contype="1" conaffinity="1" friction="1 0.005 0.0001"/>
    <geom name="table_slab" type="box" pos="0.35 0 -0.025" size="0.6 0.7 0.0249"
          rgba="0.55 0.45 0.35 1" contype="0" conaffinity="0"/>

    <!-- IsaacLab's scene_cam_front: eye (1.429, -0.082, 0.76) looking at (0.158, -0.091, 0.206);
         fovy 36.3 deg = 24 mm focal length on a 20.955 mm aperture at 320x240. -->
    <camera name="front" pos="1.429 -0.082 0.76" fovy="36.3"
            xyaxes="-0.0071 1.0000 0.0000 -0.3996 -0.0028 0.9167"/>
    <!-- IsaacLab's scene_cam_rear_left: eye (0.232, -0.279, ~0) looking at (1.367, 0.769, 0.466),
         raised to 2 cm above the table here. -->
    <camera name="rear_left" pos="0.232 -0.279 0.02" fovy="36.3"
            xyaxes="0.6784 -0.7347 0.0000 -0.2038 -0.1882 0.9608"/>

    <body name="gear_base" pos="0.5 0 0" quat="0.70710678 0 0 0.70710678" childclass="gear_part">
      <!-- Static bodies (no joints) never move; MuJoCo still wants a mass for each. -->
      <inertial pos="0 0 0.004" mass="0.5" diaginertia="4e-4 1.4e-3 1.7e-3"/>
      <geom name="base_plate" type="box" pos="0 0 0.00375" size="0.09 0.045 0.00375"
            material="base"/>
      <geom name="small_shaft" type="capsule" fromto="0.076125 0 0.004 0.076125 0 0.03"
            size="0.0075" material="shaft"/>
      <geom name="medium_shaft" type="capsule" fromto="0.030375 0 0.004 0.030375 0 0.03"
            size="0.0075" material="shaft"/>
      <geom name="large_shaft" type="capsule" fromto="-0.045375 0 0.004 -0.045375 0 0.03"
            size="0.0075" material="shaft"/>
      <site name="large_shaft" pos="-0.045375 0 0" size="0.003" rgba="1 0 0 1" group="4"/>
      <body name="small_gear" pos="0.076125 0 0">
        <inertial pos="0 0 0.0225" mass="0.02" diaginertia="3e-6 3e-6 3e-6"/>
        <geom name="small_gear" type="cylinder" fromto="0 0 0.0075 0 0 0.0375" size="0.0165"
              material="small_gear"/>
      </body>
      <body name="medium_gear" pos="0.030375 0 0">
        <inertial pos="0 0 0.0225" mass="0.05" diaginertia="1.4e-5 1.4e-5 2e-5"/>
        <geom name="medium_gear" type="cylinder" fromto="0 0 0.0075 0 0 0.0375" size="0.028"
              material="medium_gear"/>
      </body>
    </body>

    <body name="large_gear" pos="0.35 -0.2 -0.0075" childclass="gear_part">
      <freejoint name="large_gear"/>
      <inertial pos="-0.045375 0 0.022" mass="0.08" diaginertia="3.4e-5 3.4e-5 6.2e-5"/>
      <site name="large_gear_bore" pos="-0.045375 0 0" size="0.003" rgba="0 0 1 1" group="4"/>
      <!-- Hub: 12 vertical capsules (radius 0.00675) on a circle of radius 0.01525 around the bore,
           overlapping into a closed ring: hole radius 0.0085-0.0093, grip surface 0.0202-0.022,
           z 0.0085-0.0475 (segment ends 0.01525 and 0.04075). -->
      <geom name="hub0" class="gear_hub" fromto="-0.030125 0.000000 0.01525 -0.030125 0.000000 0.04075"/>
      <geom name="hub1" class="gear_hub" fromto="-0.032168 0.007625 0.01525 -0.032168 0.007625 0.04075"/>
      <geom name="hub2" class="gear_hub" fromto="-0.037750 0.013207 0.01525 -0.037750 0.013207 0.04075"/>
      <geom name="hub3" class="gear_hub" fromto="-0.045375 0.015250 0.01525 -0.045375 0.015250 0.04075"/>
      <geom name="hub4" class="gear_hub" fromto="-0.053000 0.013207 0.01525 -0.053000 0.013207 0.04075"/>
      <geom name="hub5" class="gear_hub" fromto="-0.058582 0.007625 0.01525 -0.058582 0.007625 0.04075"/>
      <geom name="hub6" class="gear_hub" fromto="-0.060625 0.000000 0.01525 -0.060625 0.000000 0.04075"/>
      <geom name="hub7" class="gear_hub" fromto="-0.058582 -0.007625 0.01525 -0.058582 -0.007625 0.04075"/>
      <geom name="hub8" class="gear_hub" fromto="-0.053000 -0.013207 0.01525 -0.053000 -0.013207 0.04075"/>
      <geom name="hub9" class="gear_hub" fromto="-0.045375 -0.015250 0.01525 -0.045375 -0.015250 0.04075"/>
      <geom name="hub10" class="gear_hub" fromto="-0.037750 -0.013207 0.01525 -0.037750 -0.013207 0.04075"/>
      <geom name="hub11" class="gear_hub" fromto="-0.032168 -0.007625 0.01525 -0.032168 -0.007625 0.04075"/>
      <!-- Disc contact: 8 horizontal capsules (radius 0.004) forming an octagon of apothem 0.033
           under the disc, bottoms on the gear's bottom face (z 0.0075). -->
      <geom name="foot0" class="gear_foot" fromto="-0.009656 0.000000 0.0115 -0.020118 0.025257 0.0115"/>
      <geom name="foot1" class="gear_foot" fromto="-0.020118 0.025257 0.0115 -0.045375 0.035719 0.0115"/>
      <geom name="foot2" class="gear_foot" fromto="-0.045375 0.035719 0.0115 -0.070632 0.025257 0.0115"/>
      <geom name="foot3" class="gear_foot" fromto="-0.070632 0.025257 0.0115 -0.081094 0.000000 0.0115"/>
      <geom name="foot4" class="gear_foot" fromto="-0.081094 0.000000 0.0115 -0.070632 -0.025257 0.0115"/>
      <geom name="foot5" class="gear_foot" fromto="-0.070632 -0.025257 0.0115 -0.045375 -0.035719 0.0115"/>
      <geom name="foot6" class="gear_foot" fromto="-0.045375 -0.035719 0.0115 -0.020118 -0.025257 0.0115"/>
      <geom name="foot7" class="gear_foot" fromto="-0.020118 -0.025257 0.0115 -0.009656 -0.000000 0.0115"/>
      <!-- Disc (visual): 8 radial boxes from radius 0.019 to apothem 0.039, z 0.0075-0.0195. -->
      <geom name="disc0" class="gear_disc" pos="-0.018582 0.011098 0.01350" size="0.0100 0.01615 0.0060" euler="0 0 0.392699"/>
      <geom name="disc1" class="gear_disc" pos="-0.034277 0.026793 0.01350" size="0.0100 0.01615 0.0060" euler="0 0 1.178097"/>
      <geom name="disc2" class="gear_disc" pos="-0.056473 0.026793 0.01350" size="0.0100 0.01615 0.0060" euler="0 0 1.963495"/>
      <geom name="disc3" class="gear_disc" pos="-0.072168 0.011098 0.01350" size="0.0100 0.01615 0.0060" euler="0 0 2.748894"/>
      <geom name="disc4" class="gear_disc" pos="-0.072168 -0.011098 0.01350" size="0.0100 0.01615 0.0060" euler="0 0 3.534292"/>
      <geom name="disc5" class="gear_disc" pos="-0.056473 -0.026793 0.01350" size="0.0100 0.01615 0.0060" euler="0 0 4.319690"/>
      <geom name="disc6" class="gear_disc" pos="-0.034277 -0.026793 0.01350" size="0.0100 0.01615 0.0060" euler="0 0 5.105088"/>
      <geom name="disc7" class="gear_disc" pos="-0.018582 -0.011098 0.01350" size="0.0100 0.01615 0.0060" euler="0 0 5.890486"/>
    </body>
  </worldbody>

  <keyframe>
    <!-- IsaacLab's ready pose (joints 1-7), fingers open (0.04 each, width 0.08); the large gear
         resting flat on the table, root at (0.35, -0.2). -->
    <key name="ready" qpos="0 -0.4 0 -1.8 0 1.8 0.785 0.04 0.04 0.35 -0.2 -0.0075 1 0 0 0"/>
  </keyframe>
</mujoco>
