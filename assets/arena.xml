<!-- Arena: a flat floor with friction, lights and a top-down camera.
     The scene builder (sncbf_mj/sim/scene.py) resizes the floor, attaches one
     robot and adds the pedestrians. Collision bits: the floor is bit 0
     (contype=1, conaffinity=1), so it touches robots but not pedestrians. -->
<mujoco model="arena">
  <compiler angle="radian"/>
  <option timestep="0.005" integrator="implicitfast" cone="elliptic"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.80" rgb2="0.74 0.74 0.72"
             width="256" height="256" mark="edge" markrgb="0.6 0.6 0.6"/>
    <material name="floor" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 12" dir="0 0 -1" directional="true" castshadow="false"
           diffuse="0.6 0.6 0.6"/>
    <!-- friction: sliding, torsional, rolling. Sliding friction 1.0 is rubber on concrete. -->
    <geom name="floor" type="plane" size="10 10 0.1" material="floor"
          friction="1.0 0.005 0.0001" contype="1" conaffinity="1"/>
    <camera name="top" pos="0 0 18" xyaxes="1 0 0 0 1 0" fovy="45"/>
  </worldbody>
</mujoco>
