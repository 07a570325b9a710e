<!--
  Franka Emika Panda for olx (MuJoCo 2.2.2), the robot alone, written for this project from the
  public numbers of the MuJoCo Menagerie model (franka_emika_panda, Apache-2.0): kinematic chain
  (body pos/quat), joint ranges, masses, inertial positions and full inertias, armature 0.1 and
  damping 1 on every joint. The Menagerie's meshes are replaced by primitives (capsules and boxes);
  every geom has density="0" and each body an explicit <inertial>, so the mass properties are
  exactly the Menagerie's and only collision shapes and visuals differ.

  How to use: this file is a <mujocoinclude> (the include format of MuJoCo 2.2.2). Include it at
  the top level of a scene's <mujoco> element, never inside <worldbody>:

      <compiler angle="radian" autolimits="true"/>
      <include file="panda_robot.xml"/>

  It brings its own <default> classes (panda, panda_finger), a <worldbody> section with the robot
  (the base link0 at the world origin: a scene places its objects in the robot base frame), the
  gripper tendon and equality, and the actuators. The including scene must use angle="radian" and
  provides the <option> (integrator="implicit", timestep 0.002 in models/panda.xml) and the
  keyframes (a keyframe covers the whole model, so it belongs to the scene).

  Actuation:
  - arm: seven torque motors, ctrl = joint torque (N·m), ctrlrange = the torque limits
    (±87 joints 1-4, ±12 joints 5-7). An operational-space controller computes these torques.
  - gripper: two slide fingers (0-0.04 m each, along the hand's ±y) coupled by a joint equality
    (finger_joint1 = finger_joint2) and driven by one motor on the tendon `width`
    (= finger_joint1 + finger_joint2, the gap between the finger pads in meters, 0-0.08). Its ctrl
    is the force each finger applies, in N (+ opens, - closes), limited to ±70 N; a PID on the
    width in Rust (olx_core::control::gripper) turns a width command into this force.

  Names: joints joint1..joint7, finger_joint1/2; actuators actuator1..actuator7, gripper; site
  `tcp` (tool centre point: hand + 0.1034 m along the hand's z, between the finger pads);
  camera `wrist` on the hand.

  Collision filtering: robot geoms have contype="0" conaffinity="1": they touch scene geoms of
  contype 1 (the floor, objects) but never each other, so the primitive link shapes cannot jam.
-->
<mujocoinclude>
  <default>
    <default class="panda">
      <joint armature="0.1" damping="1" axis="0 0 1" limited="true"/>
      <geom density="0" contype="0" conaffinity="1" condim="3" rgba="0.95 0.95 0.95 1"/>
      <motor ctrllimited="true"/>
      <default class="panda_finger">
        <joint type="slide" axis="0 1 0" range="0 0.04"/>
        <geom rgba="0.25 0.25 0.25 1" friction="1 0.005 0.0001"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="panda">
      <inertial pos="-0.041018 -0.00014 0.049974" mass="0.629769"
                fullinertia="0.00315 0.00388 0.004285 8.2904e-7 0.00015 8.2299e-6"/>
      <geom name="link0_c" type="capsule" fromto="-0.04 0 0.06 0 0 0.14" size="0.07"/>
      <body name="link1" pos="0 0 0.333">
        <inertial pos="0.003875 0.002081 -0.04762" mass="4.970684"
                  fullinertia="0.70337 0.70661 0.009117 -0.000139 0.006772 0.019169"/>
        <joint name="joint1" range="-2.8973 2.8973"/>
        <geom name="link1_c" type="capsule" fromto="0 0 -0.17 0 0 -0.02" size="0.06"/>
        <body name="link2" quat="1 -1 0 0">
          <inertial pos="-0.003141 -0.02872 0.003495" mass="0.646926"
                    fullinertia="0.007962 0.02811 0.025995 -0.003925 0.010254 0.000704"/>
          <joint name="joint2" range="-1.7628 1.7628"/>
          <geom name="link2_c" type="capsule" fromto="0 0 0 0 -0.15 0" size="0.06"/>
          <body name="link3" pos="0 -0.316 0" quat="1 1 0 0">
            <inertial pos="0.027518 0.039252 -0.066502" mass="3.228604"
                      fullinertia="0.037242 0.036155 0.01083 -0.004761 -0.011396 -0.012805"/>
            <joint name="joint3" range="-2.8973 2.8973"/>
            <geom name="link3_c" type="capsule" fromto="0 0 -0.15 0 0 -0.03" size="0.06"/>
            <geom name="link3_elbow" type="capsule" fromto="0.02 0 0 0.0825 0 0" size="0.05"/>
            <body name="link4" pos="0.0825 0 0" quat="1 1 0 0">
              <inertial pos="-0.05317 0.104419 0.027454" mass="3.587895"
                        fullinertia="0.025853 0.019552 0.028323 0.007796 -0.001332 0.008641"/>
              <joint name="joint4" range="-3.0718 -0.0698"/>
              <geom name="link4_c" type="capsule" fromto="0 0 0 -0.0825 0.12 0" size="0.055"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="1 -1 0 0">
                <inertial pos="-0.011953 0.041065 -0.038437" mass="1.225946"
                          fullinertia="0.035549 0.029474 0.008627 -0.002117 -0.004037 0.000229"/>
                <joint name="joint5" range="-2.8973 2.8973"/>
                <geom name="link5_c" type="capsule" fromto="0 0.02 -0.25 0 0.02 -0.06" size="0.05"/>
                <body name="link6" quat="1 1 0 0">
                  <inertial pos="0.060149 -0.014117 -0.010517" mass="1.666555"
                            fullinertia="0.001964 0.004354 0.005433 0.000109 -0.001158 0.000341"/>
                  <joint name="joint6" range="-0.0175 3.7525"/>
                  <geom name="link6_c" type="capsule" fromto="0 0 0 0.088 0 0" size="0.045"/>
                  <body name="link7" pos="0.088 0 0" quat="1 1 0 0">
                    <inertial pos="0.010517 -0.004252 0.061597" mass="0.735522"
                              fullinertia="0.012516 0.010027 0.004815 -0.000428 -0.001196 -0.000741"/>
                    <joint name="joint7" range="-2.8973 2.8973"/>
                    <geom name="link7_c" type="cylinder" fromto="0 0 -0.02 0 0 0.1" size="0.045"/>
                    <body name="hand" pos="0 0 0.107" quat="0.9238795 0 0 -0.3826834">
                      <inertial pos="-0.01 0 0.03" mass="0.73" diaginertia="0.001 0.0025 0.0017"/>
                      <geom name="hand_c" type="box" pos="0 0 0.03" size="0.025 0.1 0.03"/>
                      <site name="tcp" pos="0 0 0.1034" size="0.005" rgba="1 0 0 1" group="4"/>
                      <!-- 6 cm off the hand's +x side, looking along its +z (down at home)
                           at a point 6 cm beyond the fingertips, so the fingers sit in the lower
                           middle of the image; image right = hand +y. -->
                      <camera name="wrist" pos="0.06 0 0.04" xyaxes="0 1 0 0.894 0 0.447" fovy="60"/>
                      <body name="left_finger" pos="0 0 0.0584" childclass="panda_finger">
                        <inertial pos="0 0 0" mass="0.015" diaginertia="2.375e-6 2.375e-6 7.5e-7"/>
                        <joint name="finger_joint1"/>
                        <geom name="left_finger_c" type="box" pos="0 0.015 0.02"
                              size="0.01 0.007 0.02"/>
                        <!-- The pad's inner face is at the finger's y = 0: the pad gap equals
                             finger_joint1 + finger_joint2. -->
                        <geom name="left_pad" type="box" pos="0 0.004 0.0445"
                              size="0.0085 0.004 0.0085"/>
                      </body>
                      <body name="right_finger" pos="0 0 0.0584" quat="0 0 0 1"
                            childclass="panda_finger">
                        <inertial pos="0 0 0" mass="0.015" diaginertia="2.375e-6 2.375e-6 7.5e-7"/>
                        <joint name="finger_joint2"/>
                        <geom name="right_finger_c" type="box" pos="0 0.015 0.02"
                              size="0.01 0.007 0.02"/>
                        <geom name="right_pad" type="box" pos="0 0.004 0.0445"
                              size="0.0085 0.004 0.0085"/>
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
  </worldbody>

  <tendon>
    <fixed name="width">
      <joint joint="finger_joint1" coef="1"/>
      <joint joint="finger_joint2" coef="1"/>
    </fixed>
  </tendon>

  <equality>
    <joint name="fingers" joint1="finger_joint1" joint2="finger_joint2"
           solimp="0.95 0.99 0.001" solref="0.005 1"/>
  </equality>

  <actuator>
    <motor name="actuator1" class="panda" joint="joint1" ctrlrange="-87 87"/>
    <motor name="actuator2" class="panda" joint="joint2" ctrlrange="-87 87"/>
    <motor name="actuator3" class="panda" joint="joint3" ctrlrange="-87 87"/>
    <motor name="actuator4" class="panda" joint="joint4" ctrlrange="-87 87"/>
    <motor name="actuator5" class="panda" joint="joint5" ctrlrange="-12 12"/>
    <motor name="actuator6" class="panda" joint="joint6" ctrlrange="-12 12"/>
    <motor name="actuator7" class="panda" joint="joint7" ctrlrange="-12 12"/>
    <motor name="gripper" class="panda" tendon="width" ctrlrange="-70 70"/>
  </actuator>
</mujocoinclude>
