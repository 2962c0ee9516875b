<!-- Double integrator: a 0.25 m disc of 1 kg on planar slide joints, force-commanded
     (motor gear 1, so force [N] = acceleration [m/s^2]). No floor contact (contype=0);
     conaffinity=2 admits pedestrians. A light linear drag (0.05 N s/m) stands in for
     air and bearing losses. -->
<mujoco model="point_force">
  <compiler angle="radian"/>
  <worldbody>
    <body name="point" pos="0 0 0.1">
      <joint name="slide_x" type="slide" axis="1 0 0" damping="0.05"/>
      <joint name="slide_y" type="slide" axis="0 1 0" damping="0.05"/>
      <geom name="body" type="cylinder" size="0.25 0.09" mass="1.0" contype="0" conaffinity="2"
            rgba="0.55 0.3 0.8 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="fx" joint="slide_x" gear="1" ctrlrange="-2 2"/>
    <motor name="fy" joint="slide_y" gear="1" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
