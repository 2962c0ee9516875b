<!-- A 1/10-scale research car (F1TENTH-like): 0.50 m x 0.29 m, wheelbase 0.33 m,
     wheel radius 0.05 m, top speed 2 m/s.
     Bicycle-style actuation with real wheels:
       - the chassis sits on a free joint;
       - both front wheels hang on steering hinges driven by position actuators
         (limit +-0.4 rad, parallel steering: both wheels get the same angle);
       - both rear wheels are driven by velocity actuators (wheel rate = speed / 0.05 m)
         and roll on the floor with friction.
     Collision bits: robot geoms have contype=1 (touch the floor) and
     conaffinity=3 (bit 1 admits pedestrians). -->
<mujoco model="car">
  <compiler angle="radian"/>
  <default>
    <default class="car">
      <geom contype="1" conaffinity="3" friction="1.0 0.005 0.0001" rgba="0.15 0.35 0.8 1"/>
      <default class="wheel">
        <!-- cylinder axis along the wheel axle (body y) -->
        <geom type="cylinder" size="0.05 0.02" zaxis="0 1 0" mass="0.12" rgba="0.1 0.1 0.1 1"
              condim="3" priority="1" friction="1.0 0.005 0.0001"/>
        <joint type="hinge" axis="0 1 0" damping="0.001" armature="0.001"/>
      </default>
      <default class="steer">
        <joint type="hinge" axis="0 0 1" range="-0.4 0.4" limited="true" damping="0.05" armature="0.002"/>
      </default>
    </default>
  </default>
  <worldbody>
    <!-- Body origin: centre of the chassis, 0.05 m above the floor (the axle height). -->
    <body name="car" pos="0 0 0.05" childclass="car">
      <freejoint name="root"/>
      <geom name="chassis" type="box" size="0.25 0.1 0.03" pos="0 0 0.03" mass="2.5"/>
      <geom name="roof" type="box" size="0.1 0.08 0.02" pos="-0.02 0 0.08" mass="0.3"
            rgba="0.9 0.9 0.9 1"/>
      <site name="front" pos="0.165 0 0"/>
      <site name="rear" pos="-0.165 0 0"/>
      <body name="steer_left" pos="0.165 0.125 0">
        <joint name="steer_left" class="steer"/>
        <geom type="sphere" size="0.01" mass="0.02" contype="0" conaffinity="0"/>
        <body name="wheel_fl">
          <joint name="wheel_fl" class="wheel"/>
          <geom name="wheel_fl" class="wheel"/>
        </body>
      </body>
      <body name="steer_right" pos="0.165 -0.125 0">
        <joint name="steer_right" class="steer"/>
        <geom type="sphere" size="0.01" mass="0.02" contype="0" conaffinity="0"/>
        <body name="wheel_fr">
          <joint name="wheel_fr" class="wheel"/>
          <geom name="wheel_fr" class="wheel"/>
        </body>
      </body>
      <body name="wheel_rl" pos="-0.165 0.125 0">
        <joint name="wheel_rl" class="wheel"/>
        <geom name="wheel_rl" class="wheel"/>
      </body>
      <body name="wheel_rr" pos="-0.165 -0.125 0">
        <joint name="wheel_rr" class="wheel"/>
        <geom name="wheel_rr" class="wheel"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <!-- A steered front wheel swings into the chassis box; it is a grandchild of the
         chassis, so MuJoCo's parent-child filter does not cover it. -->
    <exclude body1="car" body2="wheel_fl"/>
    <exclude body1="car" body2="wheel_fr"/>
  </contact>
  <actuator>
    <position name="steer_left" joint="steer_left" kp="8" dampratio="1" ctrlrange="-0.4 0.4"/>
    <position name="steer_right" joint="steer_right" kp="8" dampratio="1" ctrlrange="-0.4 0.4"/>
    <!-- ctrl is the wheel rate [rad/s]; +-40 rad/s is +-2 m/s at the 0.05 m radius. -->
    <velocity name="drive_left" joint="wheel_rl" kv="0.15" ctrlrange="-40 40" forcerange="-0.6 0.6"/>
    <velocity name="drive_right" joint="wheel_rr" kv="0.15" ctrlrange="-40 40" forcerange="-0.6 0.6"/>
  </actuator>
</mujoco>
