# The host's view of the robot for the guarded-move example (configs/programs/guarded.al):
# configs/robot.yaml, with the waist's actual torque 0x6077 (and velocity 0x606C) mapped into
# its TPDO2, so that the program's TORQUE(j1_waist) has a value at every SYNC. Run with the
# rack that places the post: --rack configs/stanford_arm_obstacle.yaml.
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
model: stanford_arm.xml        # the host's dynamics model (inertia and gravity feed-forward)
drive_profiles:                # only a place for YAML anchors; the joints' drive: keys count
  # this project's simulated drive (docs/connecting-a-drive.md lists every key): its
  # statusword bit 14 (manufacturer-specific) is set while its brake is open
  sim: &sim {brake_open_bit: 14}
joints:
  - {name: j1_waist,       node_id: 1, eds: servo_drive.eds, encoder_counts: 131072, gear: 100, limits: [-2.9, 2.9], warning_margin: 0.1, mode: csp,
     drive: {brake_open_bit: 14, pdo: {tpdo2: ['0x606C', '0x6077']}}}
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
