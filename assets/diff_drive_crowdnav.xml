<!-- CrowdNav's unicycle robot: the Dubins base with a 0.3 m chassis (r = 0.3 m, 4 kg) with two driven wheels
     (radius 0.05 m, track 0.3 m) and two frictionless ball casters, on a free joint.
     Forward speed v and turn rate w map to wheel rates (v -/+ w * 0.15) / 0.05.
     Robot geoms: contype=1 (floor), conaffinity=3 (floor and pedestrians). -->
<mujoco model="diff_drive_crowdnav">
  <compiler angle="radian"/>
  <default>
    <default class="dd">
      <geom contype="1" conaffinity="3" rgba="0.2 0.7 0.4 1"/>
      <default class="drive_wheel">
        <geom type="cylinder" size="0.05 0.015" zaxis="0 1 0" mass="0.2" friction="1.2 0.005 0.0001"
              priority="1" rgba="0.1 0.1 0.1 1"/>
        <joint type="hinge" axis="0 1 0" damping="0.001" armature="0.002"/>
      </default>
      <default class="caster">
        <geom type="sphere" size="0.025" mass="0.05" condim="1" friction="0 0 0" priority="2"
              rgba="0.6 0.6 0.6 1"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0.05" childclass="dd">
      <freejoint name="root"/>
      <geom name="chassis" type="cylinder" size="0.3 0.04" pos="0 0 0.04" mass="3.5"/>
      <geom name="mast" type="box" size="0.04 0.03 0.05" pos="0.12 0 0.12" mass="0.1" rgba="1 1 1 1"/>
      <geom name="caster_front" class="caster" pos="0.15 0 -0.025"/>
      <geom name="caster_rear" class="caster" pos="-0.15 0 -0.025"/>
      <body name="wheel_left" pos="0 0.15 0">
        <joint name="wheel_left" class="drive_wheel"/>
        <geom name="wheel_left" class="drive_wheel"/>
      </body>
      <body name="wheel_right" pos="0 -0.15 0">
        <joint name="wheel_right" class="drive_wheel"/>
        <geom name="wheel_right" class="drive_wheel"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="drive_left" joint="wheel_left" kv="3" ctrlrange="-40 40" forcerange="-3 3"/>
    <velocity name="drive_right" joint="wheel_right" kv="3" ctrlrange="-40 40" forcerange="-3 3"/>
  </actuator>
</mujoco>
