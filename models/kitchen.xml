<!--
  Franka Kitchen for olx (MuJoCo 2.2.2), written for this project after the relay-policy-learning
  kitchen (`kitchen_relax-v1`, adept_models kitchen assets, Apache-2.0): the same world frame,
  body placements, joints, joint ranges, damping, friction loss, armature, couplings and handle
  positions; primitives instead of meshes.

  Frames: world z up, the floor at z = 0. The robot's base (link0) stands on a pedestal at
  (0, 0, 1.8), turned 90 deg about z (yaw 1.57 as in the original), so it faces world +y. The
  kitchen sits in front of it: counter top at z = 1.6 with four burners, the stove's panel
  (knobs, light switch; a block hanging from the back wall over the back burners) with its face
  at y = 0.69, wall cabinets at z = 2.4-2.8, microwave on the counter to the left.

  Robot: the Franka Panda's kinematic chain of models/panda_robot.xml (Menagerie body frames, so
  the same joint angles give the same poses) with the original kitchen Panda's mass properties
  (link masses and centres of mass of the compiled original; hand lumped into link7), its joint
  damping (100 on joints 1-4 and the fingers, 10 on joints 5-7), finger armature 5, and its
  position actuators: kp 870 (joints 1-4, force +-87 N m), 120 (joints 5-7, +-12 N m), 500 per
  finger (+-70 N). ctrl = joint position target; ctrlrange = the original's action bounds. The
  two fingers are independent slide joints (0-0.04 m each), as in the original's 9-D action.
  The robot is written out here rather than included from panda_robot.xml: that include stands
  its base at the world origin and drives the joints with torque motors, while the kitchen's
  frame puts the base at 1.8 m and the original's actuation is these position servos with
  joint damping 100 (too stiff for an explicit PD at 2 ms; the integrator treats joint damping
  implicitly). Site `end_effector` on link7 (0.21 m along its z, between the finger pads,
  oriented as link7) is the original's end-effector site; camera `wrist` on the hand. The finger
  pads are 2 x 3.2 cm boxes (the Franka's rubber pads, larger than panda_robot.xml's), centred
  on the end-effector site.

  Collision filtering: static kitchen geoms contype 1 / conaffinity 1; the kettle too; the
  robot contype 0 / conaffinity 3 (touches everything, never itself); the articulated parts
  (knobs, switch, doors) contype 2 / conaffinity 0 (touched by the robot only: their joint
  limits, not contacts, stop them, as their geometry overlaps the furniture around them).

  Timing: timestep 0.002 s, Euler integrator (joint damping implicit), as the original; the
  env steps 40 of them per 0.08 s control step. Contacts: elliptic friction cones with impratio
  10 (the original uses MuJoCo's default pyramidal cones): the primitive finger pads are small,
  and with pyramidal cones a handle pulled along the pads crept out of a 10 N grasp.
-->
<mujoco model="kitchen">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="Euler" gravity="0 0 -9.81" cone="elliptic" impratio="10"/>
  <size nconmax="300" njmax="1000"/>

  <!-- No shadow map, no multisampling, one directional light: cheap offscreen frames on CPU
       renderers (the policy images are 96x96 to 320x240). -->
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.55 0.55 0.55" specular="0.1 0.1 0.1"/>
  </visual>

  <asset>
    <material name="floor" rgba="0.55 0.5 0.45 1"/>
    <material name="counter" rgba="0.82 0.8 0.76 1"/>
    <material name="wood" rgba="0.55 0.38 0.22 1"/>
    <material name="metal" rgba="0.55 0.57 0.6 1"/>
    <material name="dark" rgba="0.2 0.2 0.22 1"/>
    <material name="burner" rgba="0.35 0.1 0.1 1"/>
    <material name="white" rgba="0.95 0.95 0.95 1"/>
    <material name="kettle" rgba="0.75 0.3 0.2 1"/>
    <material name="glass" rgba="0.3 0.35 0.4 1"/>
  </asset>

  <default>
    <default class="static">
      <geom contype="1" conaffinity="1" condim="3" friction="1 0.005 0.0001"/>
    </default>
    <default class="part">
      <joint damping="2" frictionloss="2" armature="0.01" limited="true"/>
      <geom contype="2" conaffinity="0" condim="3" friction="1 0.005 0.0001" density="0"/>
    </default>
    <default class="oven">
      <joint damping="2" armature="0.001" limited="true"/>
      <geom contype="2" conaffinity="0" condim="3" friction="1 0.005 0.0001" density="0"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" density="0"/>
    </default>
    <default class="panda">
      <joint damping="100" armature="0" axis="0 0 1" limited="true"/>
      <geom density="0" contype="0" conaffinity="3" condim="3" rgba="0.95 0.95 0.95 1"/>
      <position ctrllimited="true" forcelimited="true"/>
      <default class="panda_wrist">
        <joint damping="10"/>
      </default>
      <default class="panda_finger">
        <joint type="slide" axis="0 1 0" range="0 0.04" damping="100" armature="5"/>
        <geom rgba="0.25 0.25 0.25 1" friction="1 0.005 0.0001"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="-0.3 0.2 3.5" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="floor" class="static" type="plane" size="3 3 0.1" material="floor"/>

    <!-- The original's scene_cam (camera id 2). -->
    <camera name="scene_cam" pos="-0.9 -1.2 2.7" quat="0.8128 0.5560 -0.0980 -0.1433" fovy="45"/>
    <camera name="left_cap" pos="-1.2 -0.5 2.0" xyaxes="0.64 -0.77 0 0.3 0.25 0.92" fovy="45"/>

    <!-- Pedestal under the robot (radius 0.12 as the original's). -->
    <geom name="pedestal" class="static" type="cylinder" pos="0 0 0.9" size="0.12 0.9"
          material="dark"/>

    <body name="panda_base" pos="0 0 1.8" euler="0 0 1.57">
      <body name="link0" childclass="panda">
        <inertial pos="-0.02919 -0.0008795 0.0566" mass="2.91242"
                  diaginertia="0.01225 0.01136 0.008278"/>
        <geom name="link0_c" type="capsule" fromto="-0.04 0 0.06 0 0 0.14" size="0.07"/>
        <body name="link1" pos="0 0 0.333">
          <inertial pos="1.14e-05 -0.03127 -0.06937" mass="2.7063"
                    diaginertia="0.01603 0.01503 0.005332"/>
          <joint name="joint1" range="-2.8973 2.8973"/>
          <geom name="link1_c" type="capsule" fromto="0 0 -0.17 0 0 -0.02" size="0.06"/>
          <body name="link2" quat="1 -1 0 0">
            <inertial pos="-1.318e-05 -0.07032 0.03118" mass="2.73046"
                      diaginertia="0.01637 0.01535 0.005394"/>
            <joint name="joint2" range="-1.7628 1.7628"/>
            <geom name="link2_c" type="capsule" fromto="0 0 0 0 -0.15 0" size="0.06"/>
            <body name="link3" pos="0 -0.316 0" quat="1 1 0 0">
              <inertial pos="0.04435 0.02493 -0.03813" mass="2.04104"
                        diaginertia="0.008705 0.008526 0.003659"/>
              <joint name="joint3" range="-2.8973 2.8973"/>
              <geom name="link3_c" type="capsule" fromto="0 0 -0.15 0 0 -0.03" size="0.06"/>
              <geom name="link3_elbow" type="capsule" fromto="0.02 0 0 0.0825 0 0" size="0.05"/>
              <body name="link4" pos="0.0825 0 0" quat="1 1 0 0">
                <inertial pos="-0.03855 0.03953 0.02472" mass="2.08129"
                          diaginertia="0.009007 0.008832 0.003773"/>
                <joint name="joint4" range="-3.0718 -0.4"/>
                <geom name="link4_c" type="capsule" fromto="0 0 0 -0.0825 0.12 0" size="0.055"/>
                <body name="link5" pos="-0.0825 0.384 0" quat="1 -1 0 0">
                  <inertial pos="-6.368e-05 0.03841 -0.11" mass="3.00049"
                            diaginertia="0.02619 0.02524 0.005348"/>
                  <joint name="joint5" class="panda_wrist" range="-2.8973 2.8973"/>
                  <geom name="link5_c" type="capsule" fromto="0 0.02 -0.25 0 0.02 -0.06"
                        size="0.05"/>
                  <body name="link6" euler="1.57 0 1.57">
                    <inertial pos="0.051 0.006933 0.006169" mass="1.3235"
                              diaginertia="0.004018 0.003285 0.002079"/>
                    <joint name="joint6" class="panda_wrist" range="-1.6573 2.1127"/>
                    <geom name="link6_c" type="capsule" fromto="0 0 0 0.088 0 0" size="0.045"/>
                    <body name="link7" pos="0.088 0 0" euler="1.57 0 0.7854">
                      <inertial pos="0.001682 0.001685 0.1208" mass="1.01909"
                                diaginertia="0.003502 0.00286 0.001122"/>
                      <joint name="joint7" class="panda_wrist" range="-2.8973 2.8973"/>
                      <geom name="link7_c" type="cylinder" fromto="0 0 -0.02 0 0 0.1"
                            size="0.045"/>
                      <site name="end_effector" pos="0 0 0.21" euler="0 0 -0.785398" size="0.005"
                            rgba="1 0 0 1" group="4"/>
                      <body name="hand" pos="0 0 0.107" quat="0.9238795 0 0 -0.3826834">
                        <inertial pos="0 0 0.03" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>
                        <geom name="hand_c" type="box" pos="0 0 0.03" size="0.025 0.1 0.03"/>
                        <camera name="wrist" pos="0.06 0 0.04" xyaxes="0 1 0 0.894 0 0.447"
                                fovy="60"/>
                        <body name="left_finger" pos="0 0 0.0584" childclass="panda_finger">
                          <inertial pos="-1.579e-05 0.01187 0.04341" mass="0.0927059"
                                    diaginertia="6.571e-05 6.096e-05 1.099e-05"/>
                          <joint name="finger_joint1"/>
                          <geom name="left_finger_c" type="box" pos="0 0.015 0.02"
                                size="0.01 0.007 0.02"/>
                          <geom name="left_pad" type="box" pos="0 0.004 0.0445"
                                size="0.01 0.004 0.016"/>
                        </body>
                        <body name="right_finger" pos="0 0 0.0584" quat="0 0 0 1"
                              childclass="panda_finger">
                          <inertial pos="1.579e-05 0.01187 0.04341" mass="0.0927059"
                                    diaginertia="6.571e-05 6.096e-05 1.099e-05"/>
                          <joint name="finger_joint2"/>
                          <geom name="right_finger_c" type="box" pos="0 0.015 0.02"
                                size="0.01 0.007 0.02"/>
                          <geom name="right_pad" type="box" pos="0 0.004 0.0445"
                                size="0.01 0.004 0.016"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- Counters: one top at z = 1.6 in front of the robot and along the left wall. -->
    <geom name="counter_top" class="static" type="box" pos="-0.3 0.775 1.575"
          size="1.1 0.555 0.025" material="counter"/>
    <geom name="counter_body" class="static" type="box" pos="-0.3 0.775 0.775"
          size="1.08 0.54 0.775" material="wood"/>
    <geom name="backwall" class="static" type="box" pos="-0.3 1.36 1.9" size="1.2 0.03 1.9"
          material="white"/>
    <geom name="sidewall" class="static" type="box" pos="-1.43 0.6 1.9" size="0.03 0.8 1.9"
          material="white"/>

    <!-- Stove: the panel carrying the knobs and the light switch, over the back burners. -->
    <geom name="stove_panel" class="static" type="box" pos="-0.09 1.01 2.26"
          size="0.39 0.32 0.13" material="metal"/>

    <!-- Knobs (hinge about their local z, which points at the robot, world -y), each coupled to
         its burner's slide (burner = knob / 174). knob 1 / Burner 1: bottom right; 2: bottom
         left; 3: top right; 4: top left. Site knobN_site: the point the expert grasps. -->
    <body name="knob 1" pos="-0.133 0.678 2.23" quat="0.70710678 0.70710678 0 0" childclass="oven">
      <inertial pos="0 0 0.0255" mass="0.02" diaginertia="2.083e-05 1.835e-05 1.132e-05"/>
      <joint name="knob_Joint_1" axis="0 0 1" range="-1.57 0"/>
      <geom name="knob1_base" type="cylinder" pos="0 0 0.01" size="0.03 0.008" material="white"/>
      <geom name="knob1_grip" type="box" pos="0 0 0.035" size="0.008 0.028 0.018"
            material="white"/>
      <site name="knob1_site" pos="0 0 0.038" size="0.005" group="4"/>
    </body>
    <body name="Burner 1" pos="0.221 0.339 1.59" childclass="oven">
      <inertial pos="0 0 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
      <joint name="bottom_right_burner" type="slide" axis="1 0 0" range="-0.009 0"/>
      <geom name="burner1" class="visual" type="cylinder" pos="0 0 0.012" size="0.1 0.002"
            material="burner"/>
    </body>
    <body name="knob 2" pos="-0.256 0.678 2.23" quat="0.70710678 0.70710678 0 0" childclass="oven">
      <inertial pos="0 0 0.0255" mass="0.02" diaginertia="2.083e-05 1.835e-05 1.132e-05"/>
      <joint name="knob_Joint_2" axis="0 0 1" range="-1.57 0"/>
      <geom name="knob2_base" type="cylinder" pos="0 0 0.01" size="0.03 0.008" material="white"/>
      <geom name="knob2_grip" type="box" pos="0 0 0.035" size="0.008 0.028 0.018"
            material="white"/>
      <site name="knob2_site" pos="0 0 0.038" size="0.005" group="4"/>
    </body>
    <body name="Burner 2" pos="-0.225 0.339 1.59" childclass="oven">
      <inertial pos="0 0 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
      <joint name="bottom_left_burner" type="slide" axis="1 0 0" range="-0.009 0"/>
      <geom name="burner2" class="visual" type="cylinder" pos="0 0 0.012" size="0.1 0.002"
            material="burner"/>
    </body>
    <body name="knob 3" pos="-0.133 0.678 2.34" quat="0.70710678 0.70710678 0 0" childclass="oven">
      <inertial pos="0 0 0.0255" mass="0.02" diaginertia="2.083e-05 1.835e-05 1.132e-05"/>
      <joint name="knob_Joint_3" axis="0 0 1" range="-1.57 0"/>
      <geom name="knob3_base" type="cylinder" pos="0 0 0.01" size="0.03 0.008" material="white"/>
      <geom name="knob3_grip" type="box" pos="0 0 0.035" size="0.008 0.028 0.018"
            material="white"/>
      <site name="knob3_site" pos="0 0 0.038" size="0.005" group="4"/>
    </body>
    <body name="Burner 3" pos="0.219 0.78 1.59" childclass="oven">
      <inertial pos="0 0 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
      <joint name="top_right_burner" type="slide" axis="1 0 0" range="-0.009 0"/>
      <geom name="burner3" class="visual" type="cylinder" pos="0 0 0.012" size="0.1 0.002"
            material="burner"/>
    </body>
    <body name="knob 4" pos="-0.256 0.678 2.34" quat="0.70710678 0.70710678 0 0" childclass="oven">
      <inertial pos="0 0 0.0255" mass="0.02" diaginertia="2.083e-05 1.835e-05 1.132e-05"/>
      <joint name="knob_Joint_4" axis="0 0 1" range="-1.57 0"/>
      <geom name="knob4_base" type="cylinder" pos="0 0 0.01" size="0.03 0.008" material="white"/>
      <geom name="knob4_grip" type="box" pos="0 0 0.035" size="0.008 0.028 0.018"
            material="white"/>
      <site name="knob4_site" pos="0 0 0.038" size="0.005" group="4"/>
    </body>
    <body name="Burner 4" pos="-0.222 0.78 1.59" childclass="oven">
      <inertial pos="0 0 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
      <joint name="top_left_burner" type="slide" axis="1 0 0" range="-0.009 0"/>
      <geom name="burner4" class="visual" type="cylinder" pos="0 0 0.012" size="0.1 0.002"
            material="burner"/>
    </body>

    <!-- Light switch: a lever hinged about z at the root, its tip at (0.0315, -0.075, 0);
         flipping it toward -x (negative angle) slides the light block (light = switch / 14). -->
    <body name="lightswitchroot" pos="-0.4 0.691 2.28" childclass="oven">
      <inertial pos="-0.0046 -0.03 0" mass="0.1" diaginertia="0.001 0.001 0.001"/>
      <joint name="light_switch" axis="0 0 1" range="-0.7 0" frictionloss="1"/>
      <geom name="light_base" class="visual" type="cylinder" pos="0 0 0" size="0.025 0.01"
            material="dark"/>
      <geom name="light_lever" type="capsule" fromto="0.006 -0.015 0 0.0315 -0.075 0"
            size="0.012" material="white"/>
      <site name="light_site" pos="0.0315 -0.075 0" size="0.005" group="4"/>
    </body>
    <body name="lightblock_hinge" pos="-0.0044 0.638 2.19" childclass="oven">
      <inertial pos="0 0 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
      <joint name="light_joint" type="slide" axis="1 0 0" range="-0.05 0" frictionloss="1"/>
      <geom name="lightblock" class="visual" type="box" size="0.04 0.01 0.01" rgba="1 0.9 0.5 1"/>
    </body>

    <!-- Slide cabinet: the door slides along +x (0-0.44 m) in front of the cabinet. -->
    <body name="slidecabinet" pos="0.3 1.05 2.6">
      <geom name="slide_box" class="static" type="box" pos="0 0 0" size="0.45 0.3 0.2"
            material="wood"/>
      <body name="slidelink" pos="-0.225 -0.32 0" childclass="part">
        <inertial pos="-0.07535 -0.055 0" mass="0.34" diaginertia="0.01034 0.006967 0.004427"/>
        <joint name="slide_cabinet" type="slide" axis="1 0 0" range="0 0.44"/>
        <geom name="slide_door" type="box" size="0.22 0.01 0.19" material="white"/>
        <geom name="slide_handle" type="cylinder" pos="-0.183 -0.123 0" size="0.022 0.08"
              material="metal"/>
        <geom name="slide_handle_arm1" type="box" pos="-0.183 -0.065 0.07" size="0.01 0.055 0.01"
              material="metal"/>
        <geom name="slide_handle_arm2" type="box" pos="-0.183 -0.065 -0.07" size="0.01 0.055 0.01"
              material="metal"/>
        <site name="slide_site" pos="-0.183 -0.123 -0.05" size="0.005" group="4"/>
      </body>
    </body>

    <!-- Hinge cabinet: two doors on vertical hinges at its outer edges; the right door opens
         with a positive angle (0-1.57), the left one with a negative angle. -->
    <body name="hingecabinet" pos="-0.604 1.03 2.6">
      <geom name="hinge_box" class="static" type="box" pos="0 0 0" size="0.38 0.3 0.2"
            material="wood"/>
      <body name="hingeleftdoor" pos="-0.38 -0.32 0" childclass="part">
        <inertial pos="0.2326 -0.05365 0" mass="0.34" diaginertia="0.00797 0.004726 0.004609"/>
        <joint name="left_hinge_cabinet" axis="0 0 1" range="-1.57 0"/>
        <geom name="left_door" type="box" pos="0.19 0 0" size="0.185 0.01 0.19" material="white"/>
        <geom name="left_handle" type="cylinder" pos="0.302 -0.128 0" size="0.02 0.16"
              material="metal"/>
        <geom name="left_handle_arm1" type="box" pos="0.302 -0.069 0.14" size="0.01 0.059 0.01"
              material="metal"/>
        <geom name="left_handle_arm2" type="box" pos="0.302 -0.069 -0.14" size="0.01 0.059 0.01"
              material="metal"/>
      </body>
      <body name="hingerightdoor" pos="0.38 -0.32 0" childclass="part">
        <inertial pos="-0.2332 -0.05365 0" mass="0.34" diaginertia="0.007948 0.004729 0.00459"/>
        <joint name="right_hinge_cabinet" axis="0 0 1" range="0 1.57"/>
        <geom name="right_door" type="box" pos="-0.19 0 0" size="0.185 0.01 0.19"
              material="white"/>
        <geom name="right_handle" type="cylinder" pos="-0.302 -0.128 0" size="0.02 0.16"
              material="metal"/>
        <geom name="right_handle_arm1" type="box" pos="-0.302 -0.069 0.14" size="0.01 0.059 0.01"
              material="metal"/>
        <geom name="right_handle_arm2" type="box" pos="-0.302 -0.069 -0.14" size="0.01 0.059 0.01"
              material="metal"/>
        <site name="hinge_site" pos="-0.302 -0.128 -0.15" size="0.005" group="4"/>
      </body>
    </body>

    <!-- Microwave on the counter, turned 0.3 rad about z; its door hinges at its left front
         edge and opens with a negative angle (0 to -2.094). -->
    <body name="microwave" pos="-0.85 0.725 1.6" euler="0 0 0.3">
      <geom name="micro_box" class="static" type="box" pos="0 0.04 0.19" size="0.34 0.2 0.19"
            material="dark"/>
      <body name="microdoorroot" pos="-0.347 -0.175 0.19" childclass="part">
        <inertial pos="0.3088 -0.03985 0" mass="0.26" diaginertia="0.009786 0.006878 0.00329"/>
        <joint name="microwave" axis="0 0 1" range="-2.094 0"/>
        <geom name="micro_door" type="box" pos="0.28 -0.015 0" size="0.28 0.012 0.18"
              material="glass"/>
        <geom name="micro_handle" type="capsule" pos="0.475 -0.108 0" size="0.02 0.13"
              material="metal"/>
        <geom name="micro_handle_arm1" type="box" pos="0.475 -0.065 0.1" size="0.01 0.043 0.01"
              material="metal"/>
        <geom name="micro_handle_arm2" type="box" pos="0.475 -0.065 -0.1" size="0.01 0.043 0.01"
              material="metal"/>
        <site name="microhandle_site" pos="0.475 -0.108 0" size="0.005" group="4"/>
      </body>
    </body>

    <!-- Kettle (free body) on the front-left burner: body box, lid knob, spout, and a handle
         of two vertical posts (capsules r 0.023 at x = +-0.092, up to z 0.18) joined by a bar. -->
    <body name="kettle" pos="-0.269 0.35 1.626">
      <freejoint name="kettle"/>
      <inertial pos="-0.002864 0 0.06839" mass="0.88" diaginertia="0.008718 0.007034 0.006283"/>
      <geom name="kettle_body" class="static" type="box" pos="0 0 0.038" size="0.11 0.11 0.058"
            material="kettle" density="0" condim="4"/>
      <geom name="kettle_spout" class="visual" type="capsule" fromto="0 -0.1 0.06 0 -0.17 0.1"
            size="0.015" material="kettle"/>
      <geom name="kettle_post_left" class="static" type="capsule" fromto="-0.092 0 0.1 -0.092 0 0.2"
            size="0.023" material="dark" density="0" condim="4"/>
      <geom name="kettle_post_right" class="static" type="capsule" fromto="0.092 0 0.1 0.092 0 0.2"
            size="0.023" material="dark" density="0" condim="4"/>
      <geom name="kettle_bar" class="static" type="capsule" fromto="-0.092 0 0.22 0.092 0 0.22"
            size="0.02" material="dark" density="0" condim="4"/>
      <site name="kettle_site" pos="-0.092 0 0.15" size="0.005" group="4"/>
    </body>
  </worldbody>

  <equality>
    <joint name="burner1" joint1="bottom_right_burner" joint2="knob_Joint_1" polycoef="0 0.0057471264 0 0 0" solref="0.005 1"/>
    <joint name="burner2" joint1="bottom_left_burner" joint2="knob_Joint_2" polycoef="0 0.0057471264 0 0 0" solref="0.005 1"/>
    <joint name="burner3" joint1="top_right_burner" joint2="knob_Joint_3" polycoef="0 0.0057471264 0 0 0" solref="0.005 1"/>
    <joint name="burner4" joint1="top_left_burner" joint2="knob_Joint_4" polycoef="0 0.0057471264 0 0 0" solref="0.005 1"/>
    <joint name="light" joint1="light_joint" joint2="light_switch" polycoef="0 0.071428571 0 0 0" solref="0.005 1"/>
  </equality>

  <actuator>
    <position name="actuator1" class="panda" joint="joint1" kp="870" ctrlrange="-2.9671 2.9671" forcerange="-87 87"/>
    <position name="actuator2" class="panda" joint="joint2" kp="870" ctrlrange="-1.8326 1.8326" forcerange="-87 87"/>
    <position name="actuator3" class="panda" joint="joint3" kp="870" ctrlrange="-2.9671 2.9671" forcerange="-87 87"/>
    <position name="actuator4" class="panda" joint="joint4" kp="870" ctrlrange="-3.1416 0" forcerange="-87 87"/>
    <position name="actuator5" class="panda" joint="joint5" kp="120" ctrlrange="-2.9671 2.9671" forcerange="-12 12"/>
    <position name="actuator6" class="panda" joint="joint6" kp="120" ctrlrange="-3.7525 2.1817" forcerange="-12 12"/>
    <position name="actuator7" class="panda" joint="joint7" kp="120" ctrlrange="-2.9671 2.9671" forcerange="-12 12"/>
    <position name="finger1" class="panda" joint="finger_joint1" kp="500" ctrlrange="0 0.04" forcerange="-70 70"/>
    <position name="finger2" class="panda" joint="finger_joint2" kp="500" ctrlrange="0 0.04" forcerange="-70 70"/>
  </actuator>

  <keyframe>
    <!-- The original's init_qpos: arm, fingers open, every joint closed, kettle on the
         front-left burner. -->
    <key name="home" qpos="0.1484 -1.7685 1.8439 -2.4769 0.2603 0.7125 1.5952 0.04 0.04
                           0 0 0 0 0 0 0 0 0 0 0 0 0 0
                           -0.269 0.35 1.62 1 0 0 0"
         ctrl="0.1484 -1.7685 1.8439 -2.4769 0.2603 0.7125 1.5952 0.04 0.04"/>
  </keyframe>
</mujoco>
