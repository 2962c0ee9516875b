<!-- Pedestrian template: a kinematic (mocap) body with one vertical capsule.
     The scene builder copies it N times and sets the radius.
     Collision bits: contype=2, conaffinity=0, so a pedestrian touches only robot
     geoms (conaffinity bit 1), never the floor or another pedestrian. -->
<mujoco model="pedestrian">
  <worldbody>
    <body name="pedestrian" mocap="true" pos="0 0 0">
      <!-- The cylindrical part spans z = 0 .. 1.4 m, so at every height a robot can
           reach the footprint is a disc of exactly the capsule radius (the ORCA radius).
           The lower cap hides below the floor. The builder sets the radius. -->
      <geom name="body" type="capsule" size="0.3 0.7" pos="0 0 0.7"
            contype="2" conaffinity="0" rgba="0.85 0.35 0.2 1"/>
    </body>
  </worldbody>
</mujoco>
