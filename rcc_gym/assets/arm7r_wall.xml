<!-- The 7R arm and a wall (RCC-7R-Wall-v0).
     A 7-DOF anthropomorphic arm with KUKA-LWR-like proportions: base to shoulder
     0.31 m (a 0.10 m pedestal, then joint 1 about z and joint 2 about y, 0.21 m
     apart), shoulder to elbow 0.40 m (joints 3 z, 4 y), elbow to wrist 0.39 m
     (joints 5 z, 6 y), wrist to flange 0.08 m (joint 7 z), then a bent tool whose tip (the end-effector
     site) sits 6 cm off joint 7's axis and 5 cm beyond the flange, so that joint 7 moves it. All joint ranges are
     the paper's +-pi/2; velocity and acceleration limits live in
     rcc_gym/robots/specs.py. One capsule per link is its collision geometry. -->
<mujoco model="rcc_arm7r_wall">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01"/>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".92 .92 .92" rgb2=".85 .85 .85" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
    <material name="link" rgba="0.25 0.45 0.75 1"/>
    <material name="tool" rgba="0.95 0.6 0.1 1"/>
    <material name="joint" rgba="0.2 0.2 0.2 1"/>
    <material name="wall" rgba="0.6 0.6 0.55 0.6"/>
  </asset>
  <worldbody>
    <light pos="0.5 -1 3" dir="-0.2 0.3 -1"/>
    <geom name="floor" type="plane" size="1.5 1.5 0.01" material="grid" contype="0" conaffinity="0"/>
    <body name="lookat" pos="0.35 0 0.4"/>
    <camera name="overview" pos="1.7 -1.5 1.3" mode="targetbody" target="lookat"/>
    <!-- The wall of RCC-7R-Wall-v0: 2 cm thick, in the plane x = 0.45 m, 0.6 m wide and 0.8 m
         high, so that part of the reachable workspace (x > 0.46 m, |y| < 0.3 m) lies behind it. -->
    <geom name="wall" type="box" size="0.01 0.3 0.4" pos="0.45 0 0.4" material="wall"/>
    <body name="base">
      <geom name="base" type="cylinder" size="0.07 0.05" pos="0 0 0.05" material="joint" contype="0" conaffinity="0"/>
      <body name="link1" pos="0 0 0.1">
        <joint name="joint1" type="hinge" axis="0 0 1" range="-1.5707963267948966 1.5707963267948966"/>
        <geom name="link1" type="capsule" fromto="0 0 0 0 0 0.21" size="0.055" material="link"/>
        <body name="link2" pos="0 0 0.21">
          <joint name="joint2" type="hinge" axis="0 1 0" range="-1.5707963267948966 1.5707963267948966"/>
          <geom name="link2" type="capsule" fromto="0 0 0 0 0 0.2" size="0.05" material="link"/>
          <body name="link3" pos="0 0 0.2">
            <joint name="joint3" type="hinge" axis="0 0 1" range="-1.5707963267948966 1.5707963267948966"/>
            <geom name="link3" type="capsule" fromto="0 0 0 0 0 0.2" size="0.045" material="link"/>
            <body name="link4" pos="0 0 0.2">
              <joint name="joint4" type="hinge" axis="0 1 0" range="-1.5707963267948966 1.5707963267948966"/>
              <geom name="link4" type="capsule" fromto="0 0 0 0 0 0.2" size="0.04" material="link"/>
              <body name="link5" pos="0 0 0.2">
                <joint name="joint5" type="hinge" axis="0 0 1" range="-1.5707963267948966 1.5707963267948966"/>
                <geom name="link5" type="capsule" fromto="0 0 0 0 0 0.19" size="0.035" material="link"/>
                <body name="link6" pos="0 0 0.19">
                  <joint name="joint6" type="hinge" axis="0 1 0" range="-1.5707963267948966 1.5707963267948966"/>
                  <geom name="link6" type="capsule" fromto="0 0 0 0 0 0.04" size="0.03" material="link"/>
                  <body name="link7" pos="0 0 0.04">
                    <joint name="joint7" type="hinge" axis="0 0 1" range="-1.5707963267948966 1.5707963267948966"/>
                    <geom name="link7" type="capsule" fromto="0 0 0 0.06 0 0.05" size="0.02" material="tool"/>
                    <site name="ee" pos="0.06 0 0.05" size="0.01"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="target" mocap="true" pos="0.5 0.3 0.5">
      <geom name="target" type="sphere" size="0.02" rgba="0.9 0.2 0.2 0.8" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
