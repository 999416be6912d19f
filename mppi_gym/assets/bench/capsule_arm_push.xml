<!--
  The engine benchmark's push scene (mppi-gym bench): a 7-DOF arm of capsules on velocity
  actuators, a stick as its end effector, a free box on a table.

  The friction cone is not set here: the benchmark chooses it after loading (spec.option.cone),
  elliptic by default. With the pyramidal cone MuJoCo C and MuJoCo Warp pick other tangent frames
  for some contacts (seen for capsule-plane), so their friction pyramids, and then their
  trajectories, differ although both are right; elliptic cones do not depend on the frame, which
  makes the equivalence check sharp. The table top is a plane: box-plane is a primitive collider
  in every engine, box-box is GJK in MuJoCo Warp but a dedicated collider in MuJoCo C.
-->
<mujoco model="capsule_arm_push">
  <compiler angle="radian"/>
  <option timestep="0.02" integrator="implicitfast"/>
  <default>
    <joint damping="0.5" armature="0.05"/>
    <geom contype="4" conaffinity="1" friction="0.8 0.02 0.001"/>
    <velocity kv="20" ctrlrange="-1.5 1.5"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="3 3 0.1" contype="1" conaffinity="1"/>
    <geom name="table" type="plane" pos="0.45 0 0.4" size="0.45 0.45 0.02" contype="1"
          conaffinity="1"/>
    <geom name="pedestal" type="box" pos="0 0 0.42" size="0.06 0.06 0.02" contype="0"
          conaffinity="0"/>
    <body name="link1" pos="0 0 0.48">
      <joint name="j1" axis="0 0 1" range="-2.9 2.9"/>
      <geom name="link1" type="capsule" fromto="0 0 0 0 0 0.08" size="0.04"/>
      <body name="link2" pos="0 0 0.1">
        <joint name="j2" axis="0 1 0" range="-1.8 1.8"/>
        <geom name="link2" type="capsule" fromto="0 0 0 0 0 0.28" size="0.035"/>
        <body name="link3" pos="0 0 0.3">
          <joint name="j3" axis="0 0 1" range="-2.9 2.9"/>
          <geom name="link3" type="capsule" fromto="0 0 0 0 0 0.08" size="0.03"/>
          <body name="link4" pos="0 0 0.1">
            <joint name="j4" axis="0 1 0" range="-0.1 2.8"/>
            <geom name="link4" type="capsule" fromto="0 0 0 0 0 0.22" size="0.03"/>
            <body name="link5" pos="0 0 0.24">
              <joint name="j5" axis="0 0 1" range="-2.9 2.9"/>
              <geom name="link5" type="capsule" fromto="0 0 0 0 0 0.06" size="0.025"/>
              <body name="link6" pos="0 0 0.08">
                <joint name="j6" axis="0 1 0" range="-2 2"/>
                <geom name="link6" type="capsule" fromto="0 0 0 0 0 0.05" size="0.025"/>
                <body name="link7" pos="0 0 0.07">
                  <joint name="j7" axis="0 0 1" range="-2.9 2.9"/>
                  <geom name="stick" type="capsule" fromto="0 0 0 0 0 0.14" size="0.012"
                        contype="1" conaffinity="1"/>
                  <site name="tip" pos="0 0 0.152"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="box" pos="0.55 0 0.43">
      <freejoint/>
      <geom name="box" type="box" size="0.03 0.03 0.03" mass="0.3" contype="1" conaffinity="1"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="v1" joint="j1"/>
    <velocity name="v2" joint="j2"/>
    <velocity name="v3" joint="j3"/>
    <velocity name="v4" joint="j4"/>
    <velocity name="v5" joint="j5"/>
    <velocity name="v6" joint="j6"/>
    <velocity name="v7" joint="j7"/>
  </actuator>
  <sensor>
    <framepos name="tip_pos" objtype="site" objname="tip"/>
    <framepos name="box_pos" objtype="body" objname="box"/>
    <framequat name="box_quat" objtype="body" objname="box"/>
    <contact name="stick_box" geom1="stick" geom2="box" data="found force" reduce="maxforce"
             num="1"/>
  </sensor>
  <keyframe>
    <!-- stick upright 3 cm behind the box, the box resting on the table, 0.1 mm into it as a
         settled box is: at exactly 0 the contact is a float32 coin toss (MuJoCo Warp 4.2 drops
         it, MuJoCo C keeps it) and the engines part ways in the first step -->
    <key name="start" qpos="0 0.7589 0 1.6068 0 0.818 0  0.55 0 0.4299 1 0 0 0"/>
  </keyframe>
</mujoco>
