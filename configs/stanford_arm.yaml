# The simulated Stanford arm: MuJoCo model, bus, and one CiA 402 drive node per joint.
# Units: revolute joints in rad, N m; the prismatic boom in m, N.
model: stanford_arm.xml
servo_period_us: 1000          # drive servo and physics rate (the model's timestep is 1 ms)
bus:
  bitrate: 1000000
  sync_period_us: 10000        # expected SYNC period; 0x1006 written by the master wins
  sync_timeout_periods: 3      # SYNC missing this many periods: SYNC lost
master_node_id: 127            # the host whose heartbeat the drives watch (0x1016:01)
master_heartbeat_timeout_ms: 500  # missing this long (after a first one): fault per 0x6007
# obstacles: none here (static boxes in the scene: see stanford_arm_obstacle.yaml for the key)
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
