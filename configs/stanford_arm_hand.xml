<!--
  The Stanford arm of stanford_arm.xml (the same joints j1..j6, names, ranges, motors m1..m6,
  masses and kinematics up to the tool body) with a hand on the tool flange, a wrist
  force/torque sensor, a table and a block: the scene of a pick-and-place (issue 12).
  stanford_arm.xml itself stays the bare arm (the golden logs and the default rack use it).

  Hand. A body `hand` welded to the tool (no joint of its own, so that the wrist sensor below
  sees every load the hand carries) at the flange, 0.10 m out along the tool's x: a palm and two
  parallel fingers that open along the hand's y. ONE actuated joint, `j7_hand` (slide, the
  fingers' OPENING in m, 0 closed .. 0.1 m), moves finger A away from finger B; finger B's
  carriage (`j7_hand_b`, slide along -y) is tied to half of it by an equality constraint
  (j7_hand_b = 0.5 j7_hand). So the fingers close symmetrically about the hand's x axis
  (a block between them is centred, not pushed aside), the joint's value is the gap between
  the pads, and by virtual work the squeeze on each pad equals the motor's force (F dq = f dq:
  the gap closes by dq while each pad moves dq/2). Motor m7 on j7_hand: ctrlrange = the hand
  drive's force limit, +-40 N (the rack config's max_torque).

  Tool site. `payload` is the grip centre: midway between the pads, 0.20 m out from the tool
  body along its x (0.29 m from the wrist centre), so the host's kinematics solves for where
  the block's centre goes. The tool axis is the site's x, out of the hand between the fingers.
  The closed-form inverse (hal_hil/kinematics.py StanfordArmIK) still fits: RRP, and the X-Y-X
  wrist whose axes meet at the pitch joint; the site is only further out along the tool x.

  Wrist force/torque sensor. Site `wrist_ft` at the flange (the hand's origin, axes as the
  tool's: x out of the hand, y the opening direction) with MuJoCo <force> `wrist_force` and
  <torque> `wrist_torque` on it: the wrench between the hand and the tool, in the site's frame.
  MuJoCo reports the force and torque the parent (the tool, i.e. the arm) exerts on the hand's
  subtree (hand, fingers and whatever they hold), about the site: holding still, pointing
  down (site x = world -z), the sensor reads Fx = -(hand + load) weight (the arm holds the
  hand up, against x). sim_bridge/plant.py `MujocoPlant.wrench` returns it as (Fx, Fy, Fz,
  Tx, Ty, Tz).

  Contacts: three bits.
  * Bit 1 (as in stanford_arm.xml): the arm's links (class "link": contype 1, conaffinity 0)
    meet only geoms with conaffinity bit 1: obstacles (class "obstacle") and the table. They
    never touch each other, the pedestal, the floor, the block or the hand.
  * Bit 2: the hand's palm and fingers (class "hand": contype 2, conaffinity 0) meet geoms with
    conaffinity bit 2, the block, the table, the floor and obstacles, never each other or the
    links; the block (class "object": contype 2, conaffinity 2) meets the hand, the table, the
    floor and obstacles.
  * The table and obstacles (conaffinity 3) are static: the arm runs into them, the block rests
    on them. The floor has conaffinity 2: the block may fall onto it, the links still pass
    through it as in stanford_arm.xml.
  The model alone has contacts only between the block and what it rests on (the table); the
  rack's check of the initial pose (sim_bridge/plant.py) refuses only contacts of a body the
  joints move.

  Contact parameters. The pads (class "pad", priority 2, so their parameters govern a
  pad-block contact) have friction 1.0 (rubber on a painted block), condim 4: torsional
  friction (0.01 m) about the contact normal, so a block held by two pads does not spin about
  the grip axis under the wrist's accelerations; solref 0.01 1 (stiffer than the default
  0.02, critically damped) so the grip holds the block within a fraction of a millimetre. The
  cone is elliptic with impratio 10 (model-wide: it only touches contacts, and the bare arm has
  none), so that static friction actually sticks instead of creeping, which the pyramidal cone
  does under a steady tangential load. The block (0.04 m cube, 0.2 kg: weight 1.96 N) needs a
  squeeze above weight / (2 mu) = 0.98 N; a grasp at 20 N has a margin of 20. The block on the
  table or the floor: friction 0.6, condim 3.

  Table: a static box of 0.5 x 0.7 m, its top at z = 0.40 m, centred at x = 0.90, y = 0.10,
  clear of the pedestal. Block: at x = 0.90, y = 0.00 on the table (centre z = 0.42), where the
  hand reaches it pointing down (wrist pitch near +90 deg minus the shoulder angle); a rack
  config's `objects:` may put it elsewhere (sim_bridge/config.py).
-->
<mujoco model="stanford_arm_hand">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81" cone="elliptic"
          impratio="10"/>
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
      <geom type="box" contype="0" conaffinity="3" priority="1" condim="3"
            friction="0.6 0.005 0.0001" solref="0.004 1" solimp="0.95 0.99 0.001"
            rgba="0.8 0.35 0.2 1"/>
    </default>
    <default class="hand">
      <geom contype="2" conaffinity="0" condim="3" friction="0.6 0.005 0.0001"
            rgba="0.25 0.25 0.3 1"/>
      <default class="pad">
        <geom type="box" priority="2" condim="4" friction="1.0 0.01 0.0001"
              solref="0.01 1" solimp="0.95 0.99 0.001" rgba="0.1 0.1 0.1 1"/>
      </default>
    </default>
    <default class="object">
      <geom contype="2" conaffinity="2" condim="3" friction="0.6 0.005 0.0001"
            solref="0.01 1" solimp="0.95 0.99 0.001" rgba="0.2 0.5 0.8 1"/>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" conaffinity="2" condim="3"
          friction="0.6 0.005 0.0001" rgba="0.3 0.3 0.3 1"/>
    <geom name="table" class="obstacle" pos="0.9 0.1 0.2" size="0.25 0.35 0.2"
          rgba="0.55 0.45 0.35 1"/>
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
                  <!-- the hand, welded at the flange: everything below is what the wrist
                       sensor carries -->
                  <body name="hand" pos="0.1 0 0">
                    <site name="wrist_ft" size="0.012"/>
                    <site name="payload" pos="0.1 0 0" size="0.01"/>
                    <geom name="palm" class="hand" type="box" size="0.02 0.065 0.03"
                          pos="0.02 0 0" mass="0.3"/>
                    <!-- finger B's carriage: half the opening towards -y (equality below) -->
                    <body name="finger_b" pos="0.04 0 0">
                      <joint name="j7_hand_b" type="slide" axis="0 -1 0" range="0 0.05"
                             damping="1" armature="0.05"/>
                      <geom class="hand" type="box" size="0.04 0.005 0.018"
                            pos="0.04 -0.013 0" mass="0.05"/>
                      <geom name="pad_b" class="pad" size="0.015 0.004 0.018"
                            pos="0.06 -0.004 0" mass="0.01"/>
                      <!-- finger A, on the carriage: the whole opening towards +y -->
                      <body name="finger_a">
                        <joint name="j7_hand" type="slide" axis="0 1 0" range="0 0.1"
                               damping="5" frictionloss="0.5" armature="0.2"/>
                        <geom class="hand" type="box" size="0.04 0.005 0.018"
                              pos="0.04 0.013 0" mass="0.05"/>
                        <geom name="pad_a" class="pad" size="0.015 0.004 0.018"
                              pos="0.06 0.004 0" mass="0.01"/>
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
    <body name="block" pos="0.9 0 0.42">
      <freejoint name="block_free"/>
      <geom name="block" class="object" type="box" size="0.02 0.02 0.02" mass="0.2"/>
    </body>
  </worldbody>
  <equality>
    <!-- finger B's carriage follows half the opening: the fingers close about the hand's x -->
    <joint joint1="j7_hand_b" joint2="j7_hand" polycoef="0 0.5 0 0 0" solref="0.005 1"/>
  </equality>
  <contact>
    <!-- the pads close on each other at opening 0: no contact between the fingers (their
         classes already have no common bit; said here for the reader) -->
    <exclude body1="finger_a" body2="finger_b"/>
  </contact>
  <actuator>
    <motor name="m1" joint="j1_waist" ctrlrange="-150 150"/>
    <motor name="m2" joint="j2_shoulder" ctrlrange="-300 300"/>
    <motor name="m3" joint="j3_boom" ctrlrange="-400 400"/>
    <motor name="m4" joint="j4_wrist_roll" ctrlrange="-20 20"/>
    <motor name="m5" joint="j5_wrist_pitch" ctrlrange="-20 20"/>
    <motor name="m6" joint="j6_tool_roll" ctrlrange="-10 10"/>
    <motor name="m7" joint="j7_hand" ctrlrange="-40 40"/>
  </actuator>
  <sensor>
    <force name="wrist_force" site="wrist_ft"/>
    <torque name="wrist_torque" site="wrist_ft"/>
  </sensor>
</mujoco>
