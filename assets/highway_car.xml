<!-- A full-size car for the highway: 4.7 m x 1.9 m body, wheelbase 2.8 m, track 1.6 m,
     wheel radius 0.33 m, 1,500 kg in all.
     The same bicycle-style actuation as the 1/10 car (assets/car.xml):
       - the body sits on a free joint;
       - both front wheels hang on steering hinges driven by position servos
         (limit +-0.5 rad, parallel steering);
       - both rear wheels are driven by velocity servos (wheel rate = speed / 0.33 m),
         with a torque limit; braking sheds about 3.5 m/s per second at highway speed
         (about what the rear tyres can transmit);
       - every wheel rolls on the road with rubber-on-asphalt friction (1.0); a tyre's
         contact geometry is a 0.33 m sphere (one contact point), drawn as a cylinder.
     Collision bits: contype=1 (touches the road), conaffinity=3 (bit 1 admits traffic). -->
<mujoco model="highway_car">
  <compiler angle="radian"/>
  <default>
    <default class="hcar">
      <geom contype="1" conaffinity="3" friction="1.0 0.005 0.0001" rgba="0.85 0.2 0.15 1"/>
      <default class="hwheel">
        <!-- The tyre is a sphere for contact (one contact point, so steering is not
             resisted by a scrubbing contact patch) and touches the road only
             (conaffinity 1): the body box is what touches traffic. -->
        <geom type="sphere" size="0.33" mass="25" rgba="0.1 0.1 0.1 0" contype="1" conaffinity="1"
              condim="3" priority="1" friction="1.0 0.005 0.0001"/>
        <joint type="hinge" axis="0 1 0" damping="0.5" armature="0.5"/>
      </default>
      <default class="hsteer">
        <joint type="hinge" axis="0 0 1" range="-0.5 0.5" limited="true" damping="20" armature="1"/>
      </default>
    </default>
  </default>
  <worldbody>
    <!-- Body origin: centre of the car between the axles, at axle height (0.33 m). -->
    <body name="car" pos="0 0 0.33" childclass="hcar">
      <freejoint name="root"/>
      <geom name="chassis" type="box" size="2.35 0.95 0.3" pos="0 0 0.2" mass="1300"/>
      <geom name="cabin" type="box" size="1.2 0.85 0.25" pos="-0.3 0 0.75" mass="100"
            rgba="0.75 0.85 0.95 1"/>
      <site name="front" pos="1.4 0 0"/>
      <site name="rear" pos="-1.4 0 0"/>
      <body name="steer_left" pos="1.4 0.8 0">
        <joint name="steer_left" class="hsteer"/>
        <geom type="sphere" size="0.05" mass="5" contype="0" conaffinity="0"/>
        <body name="wheel_fl">
          <joint name="wheel_fl" class="hwheel"/>
          <geom name="wheel_fl" class="hwheel"/>
          <geom type="cylinder" size="0.33 0.11" zaxis="0 1 0" mass="0" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
        </body>
      </body>
      <body name="steer_right" pos="1.4 -0.8 0">
        <joint name="steer_right" class="hsteer"/>
        <geom type="sphere" size="0.05" mass="5" contype="0" conaffinity="0"/>
        <body name="wheel_fr">
          <joint name="wheel_fr" class="hwheel"/>
          <geom name="wheel_fr" class="hwheel"/>
          <geom type="cylinder" size="0.33 0.11" zaxis="0 1 0" mass="0" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
        </body>
      </body>
      <body name="wheel_rl" pos="-1.4 0.8 0">
        <joint name="wheel_rl" class="hwheel"/>
        <geom name="wheel_rl" class="hwheel"/>
          <geom type="cylinder" size="0.33 0.11" zaxis="0 1 0" mass="0" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
      </body>
      <body name="wheel_rr" pos="-1.4 -0.8 0">
        <joint name="wheel_rr" class="hwheel"/>
        <geom name="wheel_rr" class="hwheel"/>
          <geom type="cylinder" size="0.33 0.11" zaxis="0 1 0" mass="0" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="car" body2="wheel_fl"/>
    <exclude body1="car" body2="wheel_fr"/>
  </contact>
  <actuator>
    <position name="steer_left" joint="steer_left" kp="3000" dampratio="1" ctrlrange="-0.5 0.5"/>
    <position name="steer_right" joint="steer_right" kp="3000" dampratio="1" ctrlrange="-0.5 0.5"/>
    <!-- ctrl is the wheel rate [rad/s]; 0 .. 121 rad/s is 0 .. 40 m/s at the 0.33 m radius. -->
    <velocity name="drive_left" joint="wheel_rl" kv="400" ctrlrange="-20 121.3" forcerange="-1200 1200"/>
    <velocity name="drive_right" joint="wheel_rr" kv="400" ctrlrange="-20 121.3" forcerange="-1200 1200"/>
  </actuator>
</mujoco>
