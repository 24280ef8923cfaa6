# The host's view of a robot of plain CiA 402 drives (configs/plain_drive.eds: standard objects
# only, another vendor, 2^20 counts per motor revolution, no torque offset, no warning tracks,
# no segment tables): it matches the simulated rack configs/stanford_arm_plain.yaml. This is
# the shape of a robot.yaml for real drives (docs/connecting-a-drive.md).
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
  # a plain drive says nothing about its brake: wait its release time after Operation enabled
  plain: &plain {brake_release_ms: 100, position_window_ms: 20}
joints:
  - {name: j1_waist,       node_id: 1, eds: plain_drive.eds, encoder_counts: 1048576, gear: 100,
     limits: [-2.9, 2.9], warning_margin: 0.1, mode: csp, drive: *plain}
  - {name: j2_shoulder,    node_id: 2, eds: plain_drive.eds, encoder_counts: 1048576, gear: 160,
     limits: [-1.4, 1.4], warning_margin: 0.08, mode: csp, drive: *plain}
  - {name: j3_boom,        node_id: 3, eds: plain_drive.eds, encoder_counts: 1048576, lead: 0.005,
     limits: [0.0, 0.6], warning_margin: 0.02, mode: csp, drive: *plain}
  - {name: j4_wrist_roll,  node_id: 4, eds: plain_drive.eds, encoder_counts: 1048576, gear: 50,
     limits: [-2.9, 2.9], warning_margin: 0.1, mode: csp, drive: *plain}
  - {name: j5_wrist_pitch, node_id: 5, eds: plain_drive.eds, encoder_counts: 1048576, gear: 50,
     limits: [-1.8, 1.8], warning_margin: 0.1, mode: csp, drive: *plain}
  - {name: j6_tool_roll,   node_id: 6, eds: plain_drive.eds, encoder_counts: 1048576, gear: 50,
     limits: [-2.9, 2.9], warning_margin: 0.1, mode: csp, drive: *plain}
