<!-- CrowdNav's holonomic robot: a 0.3 m disc on planar slide joints, velocity-commanded
     (speed at most 1 m/s: sncbf_mj.robots.point.Holonomic maps its polar action).
     Stiff velocity servos (kv=200 N s/m on 2 kg: 10 ms time constant) make the
     commanded planar velocity the robot's velocity. The disc hovers 1 cm above the floor
     and has no floor contact (contype=0); conaffinity=2 admits pedestrians. -->
<mujoco model="point_holonomic">
  <compiler angle="radian"/>
  <worldbody>
    <body name="point" pos="0 0 0.1">
      <joint name="slide_x" type="slide" axis="1 0 0" damping="0"/>
      <joint name="slide_y" type="slide" axis="0 1 0" damping="0"/>
      <geom name="body" type="cylinder" size="0.3 0.09" mass="2.0" contype="0" conaffinity="2"
            rgba="0.2 0.6 0.85 1"/>
      <geom name="nose" type="box" size="0.05 0.05 0.02" pos="0.25 0 0.09" contype="0"
            conaffinity="0" mass="0" rgba="1 1 1 1"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="vx" joint="slide_x" kv="200" ctrlrange="-1 1" forcerange="-400 400"/>
    <velocity name="vy" joint="slide_y" kv="200" ctrlrange="-1 1" forcerange="-400 400"/>
  </actuator>
</mujoco>
