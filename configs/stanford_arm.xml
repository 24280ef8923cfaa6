<!--
  A six-axis arm modelled on the Stanford Arm (Scheinman, 1969) that the HAL/AL runtime drove:
  waist and shoulder revolute joints, a prismatic boom, and a three-axis wrist (roll, pitch,
  roll). Masses and inertias are of the order of the original (about 30 kg moving); joint
  ranges are the limits L1/L2 the drives' warning tracks protect. Each joint has a direct
  torque (force) motor whose ctrlrange is the drive's torque limit, reflected rotor inertia
  (armature), viscous damping and Coulomb friction (frictionloss, which the plant raises to the
  brake's holding torque while a brake is applied).

  Contacts: the links' geoms (class "link") are their collision geometry, but they collide only
  with obstacles (class "obstacle"), never with each other, the pedestal or the floor: a link's
  contype bit 1 meets only an obstacle's conaffinity bit 1. The model alone therefore has no
  contact in any pose, which keeps the arm's dynamics (and the host's inverse dynamics, which
  loads this file) free of contact forces; the rack adds a rack config's `obstacles:` as static
  boxes of class "obstacle" when its plant loads (sim_bridge/plant.py).
-->
<mujoco model="stanford_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>
  <default>
    <!-- stiff dry friction: a closed brake (frictionloss = holding torque) barely creeps -->
    <joint limited="true" solreffriction="0.002 1" solimpfriction="0.99 0.999 0.001"/>
    <geom contype="0" conaffinity="0" rgba="0.7 0.7 0.75 1"/>
    <motor ctrllimited="true"/>
    <default class="link">
      <geom contype="1" conaffinity="0"/>
    </default>
    <default class="obstacle">
      <!-- stiff (4 ms), critically damped, no margin: touching means penetrating; priority 1:
           these contact parameters, not a mix with the link's, govern a link-obstacle contact -->
      <geom type="box" contype="0" conaffinity="1" priority="1" condim="3"
            friction="0.5 0.005 0.0001" solref="0.004 1" solimp="0.95 0.99 0.001"
            rgba="0.8 0.35 0.2 1"/>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.3 0.3 0.3 1"/>
    <body name="pedestal" pos="0 0 0">
      <geom type="cylinder" size="0.15 0.2" pos="0 0 0.2" mass="40"/>
      <body name="column" pos="0 0 0.4">
        <joint name="j1_waist" type="hinge" axis="0 0 1" range="-2.9 2.9" damping="2.0"
               frictionloss="1.0" armature="0.6"/>
        <inertial pos="0 0 0.15" mass="12" diaginertia="0.25 0.25 0.12"/>
        <geom class="link" type="cylinder" size="0.1 0.15" pos="0 0 0.15"/>
        <body name="shoulder" pos="0 0 0.35">
          <joint name="j2_shoulder" type="hinge" axis="0 1 0" range="-1.4 1.4" damping="2.0"
                 frictionloss="1.0" armature="0.6"/>
          <inertial pos="0 0 0" mass="8" diaginertia="0.08 0.08 0.08"/>
          <geom class="link" type="box" size="0.1 0.1 0.1"/>
          <body name="boom" pos="0.1 0 0">
            <joint name="j3_boom" type="slide" axis="1 0 0" range="0 0.6" damping="20"
                   frictionloss="5" armature="2.0"/>
            <inertial pos="0.25 0 0" mass="5" diaginertia="0.01 0.45 0.45"/>
            <geom class="link" type="box" size="0.3 0.035 0.035" pos="0.25 0 0"/>
            <body name="wrist_roll" pos="0.58 0 0">
              <joint name="j4_wrist_roll" type="hinge" axis="1 0 0" range="-2.9 2.9"
                     damping="0.2" frictionloss="0.1" armature="0.02"/>
              <inertial pos="0.03 0 0" mass="1.2" diaginertia="0.002 0.003 0.003"/>
              <geom class="link" type="cylinder" size="0.04 0.03" pos="0.03 0 0"
                    euler="0 1.5708 0"/>
              <body name="wrist_pitch" pos="0.08 0 0">
                <joint name="j5_wrist_pitch" type="hinge" axis="0 1 0" range="-1.8 1.8"
                       damping="0.2" frictionloss="0.1" armature="0.02"/>
                <inertial pos="0.04 0 0" mass="1.0" diaginertia="0.0015 0.002 0.002"/>
                <geom class="link" type="box" size="0.04 0.035 0.035" pos="0.04 0 0"/>
                <body name="tool" pos="0.09 0 0">
                  <joint name="j6_tool_roll" type="hinge" axis="1 0 0" range="-2.9 2.9"
                         damping="0.1" frictionloss="0.05" armature="0.01"/>
                  <inertial pos="0.05 0 0" mass="0.8" diaginertia="0.001 0.0015 0.0015"/>
                  <geom class="link" type="box" size="0.05 0.05 0.01" pos="0.05 0 0"/>
                  <site name="payload" pos="0.11 0 0" size="0.01"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m1" joint="j1_waist" ctrlrange="-150 150"/>
    <motor name="m2" joint="j2_shoulder" ctrlrange="-300 300"/>
    <motor name="m3" joint="j3_boom" ctrlrange="-400 400"/>
    <motor name="m4" joint="j4_wrist_roll" ctrlrange="-20 20"/>
    <motor name="m5" joint="j5_wrist_pitch" ctrlrange="-20 20"/>
    <motor name="m6" joint="j6_tool_roll" ctrlrange="-10 10"/>
  </actuator>
</mujoco>
