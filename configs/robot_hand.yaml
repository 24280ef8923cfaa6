# The host's view of the Stanford arm with its hand and wrist force sensor (the simulated scene:
# configs/stanford_arm_hand.yaml). As configs/robot.yaml, plus the hand's drive (node 7, profile
# position) and the wrist sensor (node 8); docs/connecting-a-drive.md lists every key.
# A real integrator writes this for real drives; for the simulated arm it matches
# configs/stanford_arm.yaml (same node ids and scaling).
bus:
  interface: inproc            # python-can interface: inproc (embedded default), socketcan, ...
  channel: arm
  bitrate: 1000000
  sync_period_us: 10000
  sync_spin_us: 300            # real time without SocketCAN's broadcast manager: spin this
                               # long before each SYNC (= the period: lowest jitter, one core)
master:
  node_id: 127                 # the host's own node id (its heartbeat COB-ID is 0x77F)
  heartbeat_ms: 100            # the master's heartbeat, watched by the drives
  node_heartbeat_ms: 100       # each drive's heartbeat (0x1017)
  node_timeout_ms: 350         # a drive silent this long is lost (its device stops)
  drive_timeout_ms: 500        # the drives' 0x1016 time for the master's heartbeat
model: stanford_arm_hand.xml   # dynamics (contacts left out) and kinematics: the tool site
                               # `payload` is the grip centre between the fingers
drive_profiles:                # only a place for YAML anchors; the joints' drive: keys count
  # this project's simulated drive (docs/connecting-a-drive.md lists every key): its
  # statusword bit 14 (manufacturer-specific) is set while its brake is open
  sim: &sim {brake_open_bit: 14}
joints:
  - {name: j1_waist,       node_id: 1, eds: servo_drive.eds, encoder_counts: 131072, gear: 100, limits: [-2.9, 2.9], warning_margin: 0.1, mode: csp, drive: *sim}
  - {name: j2_shoulder,    node_id: 2, eds: servo_drive.eds, encoder_counts: 131072, gear: 160,
     limits: [-1.4, 1.4], warning_margin: 0.08, mode: csp, drive: *sim}
  - {name: j3_boom,        node_id: 3, eds: servo_drive.eds, encoder_counts: 4096, lead: 0.005,
     limits: [0.0, 0.6], warning_margin: 0.02, mode: csp, drive: *sim}
  - {name: j4_wrist_roll,  node_id: 4, eds: servo_drive.eds, encoder_counts: 16384, gear: 50,
     limits: [-2.9, 2.9], warning_margin: 0.1, mode: csp, drive: *sim}
  - {name: j5_wrist_pitch, node_id: 5, eds: servo_drive.eds, encoder_counts: 16384, gear: 50,
     limits: [-1.8, 1.8], warning_margin: 0.1, mode: csp, drive: *sim}
  - {name: j6_tool_roll,   node_id: 6, eds: servo_drive.eds, encoder_counts: 16384, gear: 50,
     limits: [-2.9, 2.9], warning_margin: 0.1, mode: csp, drive: *sim}
hand:
  name: hand                   # OPEN hand, CLOSE hand, CENTER hand in a program
  node_id: 7
  eds: servo_drive.eds
  encoder_counts: 4096
  lead: 0.002                  # m of opening per motor revolution
  limits: [0.0, 0.1]           # closed, open (m): the model's j7_hand range
  warning_margin: 0.005        # as the rack's: targets stay off the drive's warning tracks
  max_force: 40                # N: the squeeze at full output (the drive's max torque)
  speed: 0.05                  # m/s, profile velocity
  acceleration: 0.5            # m/s^2
  drive: {brake_open_bit: 14, position_window: 0.0005}
force_sensor:
  name: wrist                  # FORCE(X), MOMENT(Z) ... in a program
  node_id: 8
  eds: ft_sensor.eds
