<!-- The paper's 3R planar arm (IV-A): links 0.4, 0.3, 0.2 m, hinge joints about z.
     Joint ranges are the position limits; velocity and acceleration limits are
     given in rcc_gym/robots/specs.py (their one source of truth). -->
<mujoco model="rcc_arm3r">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01"/>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".92 .92 .92" rgb2=".85 .85 .85" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
    <material name="link" rgba="0.25 0.45 0.75 1"/>
    <material name="joint" rgba="0.2 0.2 0.2 1"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <geom name="floor" type="plane" size="1.2 1.2 0.01" pos="0 0 -0.05" material="grid" contype="0" conaffinity="0"/>
    <camera name="overview" pos="0 0 2.4" xyaxes="1 0 0 0 1 0"/>
    <body name="link1">
      <joint name="joint1" type="hinge" axis="0 0 1" range="-1.5707963267948966 1.5707963267948966"/>
      <geom name="link1" type="capsule" fromto="0 0 0 0.4 0 0" size="0.02" material="link"/>
      <body name="link2" pos="0.4 0 0">
        <joint name="joint2" type="hinge" axis="0 0 1" range="-1.5707963267948966 1.5707963267948966"/>
        <geom name="link2" type="capsule" fromto="0 0 0 0.3 0 0" size="0.018" material="link"/>
        <body name="link3" pos="0.3 0 0">
          <joint name="joint3" type="hinge" axis="0 0 1" range="-1.5707963267948966 1.5707963267948966"/>
          <geom name="link3" type="capsule" fromto="0 0 0 0.2 0 0" size="0.015" material="link"/>
          <site name="ee" pos="0.2 0 0" size="0.01"/>
        </body>
      </body>
    </body>
    <body name="target" mocap="true" pos="0.5 0.3 0">
      <geom name="target" type="sphere" size="0.02" rgba="0.9 0.2 0.2 0.8" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
