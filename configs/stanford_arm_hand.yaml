# The simulated Stanford arm with a hand, a wrist force/torque sensor, a table and a block
# (configs/stanford_arm_hand.xml; docs/scene.md): the six drives of stanford_arm.yaml (the same
# keys and values), a seventh drive for the hand and a sensor node.
# Units: revolute joints in rad, N m; the prismatic boom and the hand in m, N.
model: stanford_arm_hand.xml
servo_period_us: 1000          # drive servo and physics rate (the model's timestep is 1 ms)
bus:
  bitrate: 1000000
  sync_period_us: 10000        # expected SYNC period; 0x1006 written by the master wins
  sync_timeout_periods: 3      # SYNC missing this many periods: SYNC lost
master_node_id: 127            # the host whose heartbeat the drives watch (0x1016:01)
master_heartbeat_timeout_ms: 500  # missing this long (after a first one): fault per 0x6007
# obstacles: none here (static boxes added to the scene: see stanford_arm_obstacle.yaml); the
# table is part of the MJCF
# objects: optional; where the model's free bodies start (their shape and mass are the MJCF's).
# The program and the scene take the block's place from here. Each entry:
#   name: str           a body of the model with a free joint
#   pos: [x, y, z]      its centre in m, world frame (the table's top is z = 0.40)
#   euler: [a, b, c]    optional orientation, rad, intrinsic x-y-z; or quat: [w, x, y, z]
# Without an entry a body starts where the MJCF puts it (the block: [0.9, 0.0, 0.42]).
objects:
  - name: block                # 0.04 m cube, 0.2 kg, resting on the table
    pos: [0.9, 0.0, 0.42]
# sensors: optional; CANopen nodes on the rack that are not joints. Each entry:
#   kind: force_torque  a wrist force/torque sensor (firmware_model/ft_sensor.py,
#                       configs/ft_sensor.eds): at each SYNC it samples the wrench of the
#                       model's <force>/<torque> sensor pair on `site`
#   node_id: 1..127     not a joint's
#   site: str           the MJCF site both sensors are on
#   name: str           optional, for messages (default kind + node id)
sensors:
  - kind: force_torque
    node_id: 8
    site: wrist_ft             # the hand's flange: (Fx, Fy, Fz, Tx, Ty, Tz) in its frame
joints:
  - name: j1_waist
    node_id: 1
    # profile: full            # drive profile: full (default; configs/servo_drive.eds) or plain
    #                          # (a standard-only CiA 402 drive, configs/plain_drive.eds)
    # initial_position: 0.0    # rad or m, where the joint starts (default 0.0; inside the
    #                          # model's range)
    encoder_counts: 131072     # increments per motor revolution (0x608F:01)
    gear: 100                  # motor revolutions per joint revolution
    warning_margin: 0.1        # W1 = L1 + margin, W2 = L2 - margin (L from the model's range)
    max_torque: 150
    brake: {holding: 120, release_ms: 40, engage_ms: 30}
    gains: {kp: 4000, kd: 300, ki: 40000, integral_limit: 40}
  - name: j2_shoulder
    node_id: 2
    encoder_counts: 131072
    gear: 160
    warning_margin: 0.08
    max_torque: 300
    brake: {holding: 200, release_ms: 40, engage_ms: 30}
    gains: {kp: 4000, kd: 300, ki: 40000, integral_limit: 120}
  - name: j3_boom
    node_id: 3
    encoder_counts: 4096
    lead: 0.005                # m of boom travel per motor revolution (prismatic joints)
    warning_margin: 0.02
    max_torque: 400
    brake: {holding: 400, release_ms: 40, engage_ms: 30}
    gains: {kp: 6000, kd: 500, ki: 60000, integral_limit: 150}
  - name: j4_wrist_roll
    node_id: 4
    encoder_counts: 16384
    gear: 50
    warning_margin: 0.1
    max_torque: 20
    brake: {holding: 10, release_ms: 20, engage_ms: 20}
    gains: {kp: 60, kd: 2.5, ki: 600, integral_limit: 5}
  - name: j5_wrist_pitch
    node_id: 5
    encoder_counts: 16384
    gear: 50
    warning_margin: 0.1
    max_torque: 20
    brake: {holding: 10, release_ms: 20, engage_ms: 20}
    gains: {kp: 100, kd: 4.0, ki: 1000, integral_limit: 5}
  - name: j6_tool_roll
    node_id: 6
    encoder_counts: 16384
    gear: 50
    warning_margin: 0.1
    max_torque: 10
    brake: {holding: 5, release_ms: 20, engage_ms: 20}
    gains: {kp: 30, kd: 1.1, ki: 300, integral_limit: 2}
  - name: j7_hand              # the hand: the fingers' opening, 0 (closed) .. 0.1 m
    node_id: 7
    # profile: full (configs/servo_drive.eds): profile position (mode 1), CSP (8) and CST (10)
    encoder_counts: 4096
    lead: 0.002                # m of opening per motor revolution: 2.048e6 counts/m
    warning_margin: 0.005      # W1 = 5 mm, W2 = 95 mm
    max_torque: 40             # N: the squeeze on each pad at full output (m7's ctrlrange);
    #                          # the host grips with less by 0x6072 (per mille of 40/3 N)
    # the lead screw is self-locking: modelled as a brake that holds 30 N, so a hand that is
    # disabled keeps its fingers where they are (a held block stays held); it releases fast
    brake: {holding: 30, release_ms: 10, engage_ms: 10}
    gains: {kp: 3000, kd: 60, ki: 0, integral_limit: 0}
