<!--
  Franka Emika Panda on a floor, for olx (MuJoCo 2.2.2): the standalone robot scene that the
  controller tests and benchmarks use, and the template for the Panda task scenes.

  The robot itself (bodies, gripper tendon and equality, actuators, default classes) comes from
  panda_robot.xml through <include>; see that file for the actuation (torque motors on the arm,
  a force motor on the finger width) and the names. World frame = robot base frame: link0 stands
  on the floor at the origin, x forward, z up.

  Physics: 500 Hz (timestep 0.002) with the implicit integrator (2.2.2 has no implicitfast); the
  joint damping and armature of the Menagerie model keep the arm stable under torque control.
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicit" gravity="0 0 -9.81"/>
  <size nconmax="100" njmax="500"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="1024" offsamples="0"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.9 0.9 0.9" rgb2="0.8 0.8 0.8"
             width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0"/>
  </asset>

  <include file="panda_robot.xml"/>

  <worldbody>
    <light name="top" pos="0.3 0 2" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor" contype="1" conaffinity="1"/>
    <!-- In front of the robot, looking back at it and the workspace in front of it. -->
    <camera name="front" pos="1.6 0 0.9" xyaxes="0 1 0 -0.35 0 0.94" fovy="50"/>
  </worldbody>

  <keyframe>
    <!-- The Menagerie's home pose: joints 1-7, then the two fingers fully open (width 0.08). -->
    <key name="home" qpos="0 0 0 -1.57079 0 1.57079 -0.7853 0.04 0.04"/>
  </keyframe>
</mujoco>
