<!--
  7-DoF arm with Franka Emika Panda kinematics and a parallel-jaw gripper, written for this project.

  Kinematics: modified DH (Craig), joint i = (a_{i-1}, d_i, alpha_{i-1}); each body i is placed at
  Rx(alpha_{i-1}) * Tx(a_{i-1}) * Tz(d_i) relative to its parent and its hinge turns about the local z axis,
  i.e. body pos = (a, -sin(alpha) d, cos(alpha) d), body quat = Rx(alpha).
  The hand sits on the flange (0.107 m beyond frame 7) rotated -pi/4 about z; the tcp site is 0.1034 m
  beyond the flange, at the centre of the finger pads. tcp z = approach direction (out of the hand),
  tcp y = closing direction of the fingers (left finger opens along +y).

  Geometry: primitive capsules/boxes only (class "collision", group 3) mirrored by coloured visual geoms
  (class "visual", group 2). Arm geoms use contype=2 conaffinity=1: they touch the table and objects
  (contype=conaffinity=1 by default) but never each other, so the rough capsules cannot create spurious
  self-contacts.

  No table or floor here: scenes add them (table top at z = 0).
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <default>
    <default class="panda">
      <joint armature="0.1" damping="0.5"/>
      <position forcerange="-87 87"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0" rgba="0.92 0.92 0.95 1"/>
      </default>
      <default class="collision">
        <geom contype="2" conaffinity="1" group="3" density="0" rgba="0.3 0.5 0.8 0.4"/>
        <default class="pad">
          <geom type="box" size="0.01 0.004 0.01" condim="4" friction="1.0 0.02 0.001"
                solref="0.004 1" solimp="0.95 0.99 0.001 0.5 2" priority="1" rgba="0.15 0.15 0.15 1"/>
        </default>
      </default>
      <default class="finger">
        <joint type="slide" range="0 0.04" armature="0.01" damping="20"/>
      </default>
      <site group="4"/>
    </default>
  </default>

  <worldbody>
    <body name="link0" gravcomp="1" childclass="panda">
      <inertial pos="-0.04 0 0.06" mass="0.63" diaginertia="0.003 0.003 0.003"/>
      <geom class="visual" type="capsule" fromto="0 0 0.07 0 0 0.18" size="0.07"/>
      <geom class="collision" type="capsule" fromto="0 0 0.07 0 0 0.18" size="0.07"/>

      <body name="link1" gravcomp="1" pos="0 0 0.333">
        <inertial pos="0 -0.01 -0.07" mass="4.97" diaginertia="0.021 0.021 0.009"/>
        <joint name="joint1" range="-2.8973 2.8973"/>
        <geom class="visual" type="capsule" fromto="0 0 -0.19 0 0 -0.03" size="0.06"/>
        <geom class="collision" type="capsule" fromto="0 0 -0.19 0 0 -0.03" size="0.06"/>

        <body name="link2" gravcomp="1" quat="0.70710678 -0.70710678 0 0">
          <inertial pos="0 -0.07 0.03" mass="0.646" diaginertia="0.006 0.002 0.006"/>
          <joint name="joint2" range="-1.7628 1.7628"/>
          <geom class="visual" type="capsule" fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0 -0.2 0" size="0.06"/>
          <geom class="collision" type="capsule" fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
          <geom class="collision" type="capsule" fromto="0 0 0 0 -0.2 0" size="0.06"/>

          <body name="link3" gravcomp="1" pos="0 -0.316 0" quat="0.70710678 0.70710678 0 0">
            <inertial pos="0.03 0.03 -0.07" mass="3.23" diaginertia="0.015 0.015 0.006"/>
            <joint name="joint3" range="-2.8973 2.8973"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.15 0.0825 0 0" size="0.06"/>
            <geom class="collision" type="capsule" fromto="0 0 -0.15 0.0825 0 0" size="0.06"/>

            <body name="link4" gravcomp="1" pos="0.0825 0 0" quat="0.70710678 0.70710678 0 0">
              <inertial pos="-0.05 0.1 0.03" mass="3.59" diaginertia="0.015 0.006 0.015"/>
              <joint name="joint4" range="-3.0718 -0.0698"/>
              <geom class="visual" type="capsule" fromto="0 0 -0.05 0 0 0.05" size="0.06"/>
              <geom class="visual" type="capsule" fromto="0 0 0 -0.0825 0.1 0" size="0.06"/>
              <geom class="collision" type="capsule" fromto="0 0 -0.05 0 0 0.05" size="0.06"/>
              <geom class="collision" type="capsule" fromto="0 0 0 -0.0825 0.1 0" size="0.06"/>

              <body name="link5" gravcomp="1" pos="-0.0825 0.384 0" quat="0.70710678 -0.70710678 0 0">
                <inertial pos="0 0.04 -0.11" mass="1.23" diaginertia="0.012 0.011 0.003"/>
                <joint name="joint5" range="-2.8973 2.8973"/>
                <geom class="visual" type="capsule" fromto="0 0 -0.27 0 0 -0.06" size="0.055"/>
                <geom class="collision" type="capsule" fromto="0 0 -0.27 0 0 -0.06" size="0.055"/>

                <body name="link6" gravcomp="1" quat="0.70710678 0.70710678 0 0">
                  <inertial pos="0.05 -0.01 0.01" mass="1.67" diaginertia="0.002 0.004 0.004"/>
                  <joint name="joint6" range="-0.0175 3.7525"/>
                  <geom class="visual" type="capsule" fromto="0 0 -0.04 0 0 0.02" size="0.05"/>
                  <geom class="visual" type="capsule" fromto="0 0 0 0.088 0 0" size="0.045"/>
                  <geom class="collision" type="capsule" fromto="0 0 -0.04 0 0 0.02" size="0.05"/>
                  <geom class="collision" type="capsule" fromto="0 0 0 0.088 0 0" size="0.045"/>

                  <body name="link7" gravcomp="1" pos="0.088 0 0" quat="0.70710678 0.70710678 0 0">
                    <inertial pos="0 0 0.08" mass="0.735" diaginertia="0.001 0.001 0.001"/>
                    <joint name="joint7" range="-2.8973 2.8973"/>
                    <geom class="visual" type="capsule" fromto="0 0 -0.02 0 0 0.07" size="0.045"/>
                    <geom class="collision" type="capsule" fromto="0 0 -0.02 0 0 0.07" size="0.045"/>
                    <site name="flange" pos="0 0 0.107"/>

                    <body name="hand" gravcomp="1" pos="0 0 0.107" quat="0.92387953 0 0 -0.38268343">
                      <inertial pos="0 0 0.03" mass="0.73" diaginertia="0.0027 0.00037 0.0026"/>
                      <geom class="visual" type="box" pos="0 0 0.029" size="0.025 0.1 0.029"
                            rgba="0.95 0.95 0.95 1"/>
                      <geom name="hand_box" class="collision" type="box" pos="0 0 0.029"
                            size="0.025 0.1 0.029"/>
                      <site name="tcp" pos="0 0 0.1034" size="0.005" rgba="1 0 0 1"/>

                      <body name="left_finger" gravcomp="1" pos="0 0 0.0584">
                        <inertial pos="0 0.012 0.03" mass="0.02" diaginertia="5e-6 5e-6 2e-6"/>
                        <joint name="finger_joint1" class="finger" axis="0 1 0"/>
                        <geom class="visual" type="box" pos="0 0.014 0.0275" size="0.01 0.006 0.0275"/>
                        <geom name="left_finger_box" class="collision" type="box" pos="0 0.014 0.0275"
                              size="0.01 0.006 0.0275"/>
                        <geom name="left_pad" class="pad" pos="0 0.004 0.045"/>
                      </body>
                      <body name="right_finger" gravcomp="1" pos="0 0 0.0584">
                        <inertial pos="0 -0.012 0.03" mass="0.02" diaginertia="5e-6 5e-6 2e-6"/>
                        <joint name="finger_joint2" class="finger" axis="0 -1 0"/>
                        <geom class="visual" type="box" pos="0 -0.014 0.0275" size="0.01 0.006 0.0275"/>
                        <geom name="right_finger_box" class="collision" type="box" pos="0 -0.014 0.0275"
                              size="0.01 0.006 0.0275"/>
                        <geom name="right_pad" class="pad" pos="0 -0.004 0.045"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- length = opening width between the pads [m] -->
    <fixed name="finger_width">
      <joint joint="finger_joint1" coef="1"/>
      <joint joint="finger_joint2" coef="1"/>
    </fixed>
  </tendon>

  <equality>
    <joint joint1="finger_joint1" joint2="finger_joint2" polycoef="0 1 0 0 0" solref="0.005 1"
           solimp="0.95 0.99 0.001"/>
  </equality>

  <actuator>
    <position class="panda" name="actuator1" joint="joint1" kp="4500" kv="450" ctrlrange="-3.0973 3.0973"/>
    <position class="panda" name="actuator2" joint="joint2" kp="4500" kv="450" ctrlrange="-1.9628 1.9628"/>
    <position class="panda" name="actuator3" joint="joint3" kp="3500" kv="350" ctrlrange="-3.0973 3.0973"/>
    <position class="panda" name="actuator4" joint="joint4" kp="3500" kv="350" ctrlrange="-3.2718 0.1302"/>
    <position class="panda" name="actuator5" joint="joint5" kp="2000" kv="200" ctrlrange="-3.0973 3.0973"
              forcerange="-12 12"/>
    <position class="panda" name="actuator6" joint="joint6" kp="2000" kv="200" ctrlrange="-0.2175 3.9525"
              forcerange="-12 12"/>
    <position class="panda" name="actuator7" joint="joint7" kp="2000" kv="200" ctrlrange="-3.0973 3.0973"
              forcerange="-12 12"/>
    <!-- ctrl = commanded opening width [m]; the tendon force is the force each pad presses with. Stiff
         (kp 1e4 N/m, saturating at 70 N for objects wider than 7 mm) and without kv: actuator damping
         under a clamped force makes the light fingers chatter with implicitfast. Finger speed comes from
         the controller slewing ctrl (robot.controller.GRIPPER_SPEED_M_S). -->
    <position name="gripper" tendon="finger_width" kp="10000" ctrlrange="0 0.08"
              forcerange="-70 70"/>
  </actuator>

  <keyframe>
    <key name="home"
         qpos="0 -0.78539816 0 -2.35619449 0 1.57079633 0.78539816 0.04 0.04"
         ctrl="0 -0.78539816 0 -2.35619449 0 1.57079633 0.78539816 0.08"/>
  </keyframe>
</mujoco>
