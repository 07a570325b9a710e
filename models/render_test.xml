<!-- Small scene for offscreen-rendering tests, examples and benchmarks (MuJoCo 2.2.2).
     A checkered floor, three free bodies (box, sphere, capsule) that fall and settle, a hinged
     pendulum, and two cameras: "front" (oblique) and "top" (straight down from 1.2 m). -->
<mujoco model="render_test">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicit"/>

  <visual>
    <!-- Offscreen buffer bounds every rendered image (Renderer checks it). -->
    <global offwidth="320" offheight="240"/>
    <!-- Cheap on CPU renderers: small shadow map, no multisampling. -->
    <quality shadowsize="1024" offsamples="0"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.1 0.15 0.25"
             width="64" height="64"/>
    <texture name="checker" type="2d" builtin="checker" rgb1="0.85 0.85 0.85"
             rgb2="0.35 0.35 0.4" width="128" height="128"/>
    <material name="floor" texture="checker" texrepeat="6 6" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0.5 -0.5 2.5" dir="-0.2 0.2 -1" directional="true"
           diffuse="0.7 0.7 0.7"/>
    <geom name="floor" type="plane" size="1.5 1.5 0.05" material="floor"/>

    <camera name="front" pos="0 -1.3 0.8" xyaxes="1 0 0 0 0.5 0.866"/>
    <camera name="top" pos="0 0 1.2"/>

    <body name="box" pos="-0.25 0.05 0.3">
      <freejoint name="box"/>
      <geom name="box" type="box" size="0.08 0.08 0.08" rgba="0.85 0.2 0.15 1" mass="0.5"/>
    </body>
    <body name="ball" pos="0.2 0.15 0.45">
      <freejoint name="ball"/>
      <geom name="ball" type="sphere" size="0.07" rgba="0.2 0.7 0.25 1" mass="0.3"/>
    </body>
    <body name="capsule" pos="0.05 -0.25 0.6" euler="0 1.2 0.4">
      <freejoint name="capsule"/>
      <geom name="capsule" type="capsule" size="0.04 0.1" rgba="0.2 0.35 0.9 1" mass="0.3"/>
    </body>

    <body name="post" pos="0.45 -0.3 0">
      <geom name="post" type="cylinder" size="0.02 0.25" pos="0 0 0.25" rgba="0.6 0.6 0.6 1"/>
      <body name="arm" pos="0 0 0.5">
        <joint name="swing" type="hinge" axis="1 0 0" damping="0.01"/>
        <geom name="arm" type="capsule" fromto="0 0 0 0 0.2 0" size="0.015"
              rgba="0.9 0.75 0.2 1" mass="0.1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
