<!--
  Two ARX-5 (ARX L5) arms for olx (MuJoCo 2.2.2), written for this project from the public numbers
  of the MuJoCo Menagerie model arx_l5 (BSD-3-Clause, ARXrobotics): kinematic chain (body pos and
  quat), joint axes and ranges, link masses, inertial frames and inertias, joint frictionloss 0.3
  and armature 0.005, the finger coupling (joint8 = -joint7) and the position-servo gains. The
  Menagerie's meshes are replaced by primitives (capsules, cylinders, boxes; the finger boxes are
  the Menagerie's own collision boxes); every geom has density="0" and each body an explicit
  <inertial>, so the mass properties are exactly the Menagerie's.

  Layout: a table top at z = 0 (the arms' base plane; the floor 0.75 m below), the left arm's base
  at y = +0.3 and the right arm's at y = -0.3, both facing +x. Names carry the prefix left_ or
  right_: joints joint1..joint8 (7, 8: the fingers, slides of 0-0.044 m each), site tcp (between
  the finger pads, 0.137 m along link6's x), camera wrist on link6 (the Menagerie's wrist camera
  pose, fovy 58 degrees: the D405's vertical field of view at 1280x720); camera overhead above the
  table.

  Actuation: joint-position servos, as on the robot's low-level controller: a general actuator per
  arm joint and one on joint7 for the gripper, force = kp (ctrl - q) - kv qdot (the Menagerie's kp,
  kv: joints 1-3 80/5, joint 4 40/5, joints 5-6 10/1.5, gripper 40/5), ctrl = the joint target,
  ctrlrange = the joint range, forcerange = the Menagerie's (+-100 N.m arm, +-10 N fingers). The
  Euler integrator treats the kv terms explicitly; with these gains
  and the armature the wrist links are stable at a 2 ms step (tested), and Euler steps the pill
  scene (up to 24 free bodies) about 2x faster than the implicit integrator (examples/bench_pill.rs). Gravity is compensated outside the model (olx_tasks::arx5 adds the bias forces of the
  arm dofs to qfrc_applied every step, as the ARX SDK's gravity compensation does).

  Collision filtering: robot geoms have contype="0" conaffinity="1" (they touch the table and
  objects of contype 1, never each other); the finger pads are contype 1 so that they also touch
  each other.
-->
<mujoco model="arx5_bimanual">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="Euler" cone="elliptic" impratio="10"/>
  <size nconmax="400" njmax="1200"/>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <default>
    <default class="arx">
      <joint frictionloss="0.3" armature="0.005"/>
      <default class="arx_col">
        <geom density="0" contype="0" conaffinity="1" rgba="0.75 0.75 0.78 1" friction="1 0.005 0.0001"/>
      </default>
      <default class="arx_vis">
        <geom density="0" contype="0" conaffinity="0"/>
      </default>
      <default class="arx_pad">
        <geom density="0" contype="1" conaffinity="1" rgba="0.15 0.15 0.15 1" friction="1.5 0.01 0.0001" condim="4"/>
      </default>
      <default class="arx_finger">
        <joint type="slide" axis="0 1 0" frictionloss="0" armature="0.005"/>
      </default>
    </default>
  </default>
  <worldbody>
    <light name="top" pos="0.3 0 1.5" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>
    <geom name="floor" type="plane" size="2 2 0.05" pos="0 0 -0.75" rgba="0.4 0.4 0.4 1"/>
    <geom name="table" type="box" size="0.5 0.7 0.02" pos="0.3 0 -0.02" rgba="0.55 0.45 0.35 1" friction="1 0.005 0.0001"/>
    <camera name="overhead" pos="0.55 0 0.9" xyaxes="0 -1 0 1 0 0" fovy="58"/>
    <body childclass="arx" name="arms">
    <body name="left_base" pos="0 0.3 0">
      <geom class="arx_col" type="cylinder" size="0.045 0.028" pos="0 0 0.028" rgba="0.2 0.2 0.2 1"/>
      <body name="left_link1" pos="0 0 0.0565">
        <inertial pos="0.0050395 -0.0077407 0.020897" quat="0.632157 0.714526 -0.263733 0.142391" mass="0.096804" diaginertia="1.18945e-4 9.40205e-5 4.70346e-5"/>
        <joint name="left_joint1" axis="0 0 1" range="-3.14 3.14"/>
        <geom class="arx_col" type="cylinder" size="0.032 0.025" pos="0 0 0.022"/>
        <body name="left_link2" pos="0.02 0 0.047">
          <inertial pos="-0.12992 -0.0011822 -2.6366e-5" quat="0.501263 0.501263 0.498734 0.498734" mass="1.1988" diaginertia="0.0164704 0.01646 6.49595e-4"/>
          <joint name="left_joint2" axis="0 1 0" range="0 3.14"/>
          <geom class="arx_col" type="capsule" fromto="0 0 0 -0.264 0 0" size="0.026"/>
          <body name="left_link3" pos="-0.264 0 0" quat="-3.67321e-6 -1 0 0">
            <inertial pos="0.16181 0.0011723 -0.05455" quat="0.518857 0.484372 0.465704 0.52848" mass="0.84082" diaginertia="0.0084909 0.00841207 7.47034e-4"/>
            <joint name="left_joint3" axis="0 1 0" range="0 3.14"/>
            <geom class="arx_col" type="capsule" fromto="0 0 0 0.245 0 -0.06" size="0.022"/>
            <geom class="arx_vis" type="box" size="0.02 0.021 0.012" pos="0.12 0 -0.03" rgba="0.8 0.1 0.1 1"/>
            <body name="left_link4" pos="0.245 -5e-5 -0.06">
              <inertial pos="0.041751 0.0054236 -0.03337" quat="0.919386 -0.0641253 0.311071 -0.23206" mass="0.12432" diaginertia="3.03193e-4 2.35316e-4 1.01491e-4"/>
              <joint name="left_joint4" axis="0 1 0" range="-1.7 1.7"/>
              <geom class="arx_col" type="capsule" fromto="0 0 0 0.073914 0 -0.083391" size="0.02"/>
              <body name="left_link5" pos="0.073914 5e-5 -0.083391">
                <inertial pos="-8.3435e-5 -1.5428e-5 0.052216" quat="0.998247 0 -0.0591776 0" mass="0.63601" diaginertia="8.48329e-4 8.2e-4 2.51671e-4"/>
                <joint name="left_joint5" axis="0 0 1" range="-1.7 1.7"/>
                <geom class="arx_col" type="capsule" fromto="0 0 0 0.025286 0 0.083391" size="0.022"/>
                <body name="left_link6" pos="0.025286 0 0.083391" quat="-3.67321e-6 1 0 0">
                  <inertial pos="0.041697 2.4368e-5 1.4464e-4" quat="0.5 0.5 -0.5 0.5" mass="0.44089" diaginertia="5e-4 3.8e-4 2.8e-4"/>
                  <joint name="left_joint6" axis="1 0 0" range="-3.14 3.14"/>
                  <geom class="arx_col" type="box" size="0.035 0.04 0.022" pos="0.045 0 0"/>
                  <site name="left_tcp" pos="0.137 0 0" size="0.006" rgba="0 1 0 1" group="3"/>
                  <camera name="left_wrist" pos="0.0475 0 0.075" euler="0 -1.1 -1.5708" fovy="58"/>
                  <body name="left_link7" pos="0.08657 0.024896 -0.0002436">
                    <inertial pos="-3.5522e-4 -0.007827 -0.0029883" quat="0.5 0.5 0.5 0.5" mass="0.064798" diaginertia="3e-5 3e-5 2e-5"/>
                    <joint name="left_joint7" class="arx_finger" range="0 0.044"/>
                    <geom class="arx_pad" type="box" size=".02 .002 .00525" pos="0.05 -0.023 0"/>
                    <geom class="arx_pad" type="box" size=".015 .002 .018" pos="0.015 -0.023 0"/>
                  </body>
                  <body name="left_link8" pos="0.08657 -0.0249 -0.00024366">
                    <inertial pos="-3.55223e-4 0.00782769 0.00242006" quat="0.5 0.5 0.5 0.5" mass="0.0647982" diaginertia="3e-5 3e-5 2e-5"/>
                    <joint name="left_joint8" class="arx_finger" range="-0.044 0"/>
                    <geom class="arx_pad" type="box" size=".02 .002 .00525" pos="0.05 0.023 0"/>
                    <geom class="arx_pad" type="box" size=".015 .002 .018" pos="0.015 0.023 0"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="right_base" pos="0 -0.3 0">
      <geom class="arx_col" type="cylinder" size="0.045 0.028" pos="0 0 0.028" rgba="0.2 0.2 0.2 1"/>
      <body name="right_link1" pos="0 0 0.0565">
        <inertial pos="0.0050395 -0.0077407 0.020897" quat="0.632157 0.714526 -0.263733 0.142391" mass="0.096804" diaginertia="1.18945e-4 9.40205e-5 4.70346e-5"/>
        <joint name="right_joint1" axis="0 0 1" range="-3.14 3.14"/>
        <geom class="arx_col" type="cylinder" size="0.032 0.025" pos="0 0 0.022"/>
        <body name="right_link2" pos="0.02 0 0.047">
          <inertial pos="-0.12992 -0.0011822 -2.6366e-5" quat="0.501263 0.501263 0.498734 0.498734" mass="1.1988" diaginertia="0.0164704 0.01646 6.49595e-4"/>
          <joint name="right_joint2" axis="0 1 0" range="0 3.14"/>
          <geom class="arx_col" type="capsule" fromto="0 0 0 -0.264 0 0" size="0.026"/>
          <body name="right_link3" pos="-0.264 0 0" quat="-3.67321e-6 -1 0 0">
            <inertial pos="0.16181 0.0011723 -0.05455" quat="0.518857 0.484372 0.465704 0.52848" mass="0.84082" diaginertia="0.0084909 0.00841207 7.47034e-4"/>
            <joint name="right_joint3" axis="0 1 0" range="0 3.14"/>
            <geom class="arx_col" type="capsule" fromto="0 0 0 0.245 0 -0.06" size="0.022"/>
            <geom class="arx_vis" type="box" size="0.02 0.021 0.012" pos="0.12 0 -0.03" rgba="0.8 0.1 0.1 1"/>
            <body name="right_link4" pos="0.245 -5e-5 -0.06">
              <inertial pos="0.041751 0.0054236 -0.03337" quat="0.919386 -0.0641253 0.311071 -0.23206" mass="0.12432" diaginertia="3.03193e-4 2.35316e-4 1.01491e-4"/>
              <joint name="right_joint4" axis="0 1 0" range="-1.7 1.7"/>
              <geom class="arx_col" type="capsule" fromto="0 0 0 0.073914 0 -0.083391" size="0.02"/>
              <body name="right_link5" pos="0.073914 5e-5 -0.083391">
                <inertial pos="-8.3435e-5 -1.5428e-5 0.052216" quat="0.998247 0 -0.0591776 0" mass="0.63601" diaginertia="8.48329e-4 8.2e-4 2.51671e-4"/>
                <joint name="right_joint5" axis="0 0 1" range="-1.7 1.7"/>
                <geom class="arx_col" type="capsule" fromto="0 0 0 0.025286 0 0.083391" size="0.022"/>
                <body name="right_link6" pos="0.025286 0 0.083391" quat="-3.67321e-6 1 0 0">
                  <inertial pos="0.041697 2.4368e-5 1.4464e-4" quat="0.5 0.5 -0.5 0.5" mass="0.44089" diaginertia="5e-4 3.8e-4 2.8e-4"/>
                  <joint name="right_joint6" axis="1 0 0" range="-3.14 3.14"/>
                  <geom class="arx_col" type="box" size="0.035 0.04 0.022" pos="0.045 0 0"/>
                  <site name="right_tcp" pos="0.137 0 0" size="0.006" rgba="0 1 0 1" group="3"/>
                  <camera name="right_wrist" pos="0.0475 0 0.075" euler="0 -1.1 -1.5708" fovy="58"/>
                  <body name="right_link7" pos="0.08657 0.024896 -0.0002436">
                    <inertial pos="-3.5522e-4 -0.007827 -0.0029883" quat="0.5 0.5 0.5 0.5" mass="0.064798" diaginertia="3e-5 3e-5 2e-5"/>
                    <joint name="right_joint7" class="arx_finger" range="0 0.044"/>
                    <geom class="arx_pad" type="box" size=".02 .002 .00525" pos="0.05 -0.023 0"/>
                    <geom class="arx_pad" type="box" size=".015 .002 .018" pos="0.015 -0.023 0"/>
                  </body>
                  <body name="right_link8" pos="0.08657 -0.0249 -0.00024366">
                    <inertial pos="-3.55223e-4 0.00782769 0.00242006" quat="0.5 0.5 0.5 0.5" mass="0.0647982" diaginertia="3e-5 3e-5 2e-5"/>
                    <joint name="right_joint8" class="arx_finger" range="-0.044 0"/>
                    <geom class="arx_pad" type="box" size=".02 .002 .00525" pos="0.05 0.023 0"/>
                    <geom class="arx_pad" type="box" size=".015 .002 .018" pos="0.015 0.023 0"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    </body>
  </worldbody>
  <equality>
    <joint name="left_finger_coupling" joint1="left_joint8" joint2="left_joint7" polycoef="0 -1 0 0 0"/>
    <joint name="right_finger_coupling" joint1="right_joint8" joint2="right_joint7" polycoef="0 -1 0 0 0"/>
  </equality>
  <contact>
    <exclude body1="left_base" body2="left_link1"/>
    <exclude body1="right_base" body2="right_link1"/>
  </contact>
  <actuator>
    <general name="left_act1" joint="left_joint1" gainprm="80" biastype="affine" biasprm="0 -80 -5" ctrllimited="true" ctrlrange="-3.14 3.14" forcelimited="true" forcerange="-100 100"/>
    <general name="left_act2" joint="left_joint2" gainprm="80" biastype="affine" biasprm="0 -80 -5" ctrllimited="true" ctrlrange="0 3.14" forcelimited="true" forcerange="-100 100"/>
    <general name="left_act3" joint="left_joint3" gainprm="80" biastype="affine" biasprm="0 -80 -5" ctrllimited="true" ctrlrange="0 3.14" forcelimited="true" forcerange="-100 100"/>
    <general name="left_act4" joint="left_joint4" gainprm="40" biastype="affine" biasprm="0 -40 -5" ctrllimited="true" ctrlrange="-1.7 1.7" forcelimited="true" forcerange="-100 100"/>
    <general name="left_act5" joint="left_joint5" gainprm="10" biastype="affine" biasprm="0 -10 -1.5" ctrllimited="true" ctrlrange="-1.7 1.7" forcelimited="true" forcerange="-100 100"/>
    <general name="left_act6" joint="left_joint6" gainprm="10" biastype="affine" biasprm="0 -10 -1.5" ctrllimited="true" ctrlrange="-3.14 3.14" forcelimited="true" forcerange="-100 100"/>
    <general name="left_gripper" joint="left_joint7" gainprm="40" biastype="affine" biasprm="0 -40 -5" ctrllimited="true" ctrlrange="0 0.044" forcelimited="true" forcerange="-10 10"/>
    <general name="right_act1" joint="right_joint1" gainprm="80" biastype="affine" biasprm="0 -80 -5" ctrllimited="true" ctrlrange="-3.14 3.14" forcelimited="true" forcerange="-100 100"/>
    <general name="right_act2" joint="right_joint2" gainprm="80" biastype="affine" biasprm="0 -80 -5" ctrllimited="true" ctrlrange="0 3.14" forcelimited="true" forcerange="-100 100"/>
    <general name="right_act3" joint="right_joint3" gainprm="80" biastype="affine" biasprm="0 -80 -5" ctrllimited="true" ctrlrange="0 3.14" forcelimited="true" forcerange="-100 100"/>
    <general name="right_act4" joint="right_joint4" gainprm="40" biastype="affine" biasprm="0 -40 -5" ctrllimited="true" ctrlrange="-1.7 1.7" forcelimited="true" forcerange="-100 100"/>
    <general name="right_act5" joint="right_joint5" gainprm="10" biastype="affine" biasprm="0 -10 -1.5" ctrllimited="true" ctrlrange="-1.7 1.7" forcelimited="true" forcerange="-100 100"/>
    <general name="right_act6" joint="right_joint6" gainprm="10" biastype="affine" biasprm="0 -10 -1.5" ctrllimited="true" ctrlrange="-3.14 3.14" forcelimited="true" forcerange="-100 100"/>
    <general name="right_gripper" joint="right_joint7" gainprm="40" biastype="affine" biasprm="0 -40 -5" ctrllimited="true" ctrlrange="0 0.044" forcelimited="true" forcerange="-10 10"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="0 0.251 0.314 0 0 0 0.044 -0.044 0 0.251 0.314 0 0 0 0.044 -0.044" ctrl="0 0.251 0.314 0 0 0 0.044 0 0.251 0.314 0 0 0 0.044"/>
  </keyframe>
</mujoco>
