"""``hal-drive-demo``: one simulated CiA 402 drive doing a seed-style segment-table move.

Until the full arm exists (sim_bridge issue 3, hal_hil issue 4) this is the project's main job on
the embedded default: everything in one process, in virtual time, with canopen's own master-side
SDO client talking to the node over a frame-level link. It boots the node, configures it by SDO,
enables it through the CiA 402 state machine, downloads a location table (quintic segments
with THEN tags) and an inertia table, starts the move on a SYNC, follows the joint status, and
reports the resting point once the node has terminated the move and closed its brake.

    hal-drive-demo [--candump run.log] [--gravity 6.0] [--out DIR] [--no-plots]

It writes a run folder (docs/run-folder.md, "jobs"): ``runs/drive-demo-<timestamp>/`` or
``--out DIR``, with the candump log, ``summary.json`` / ``summary.txt`` and ``bus_load.png``.
"""

from __future__ import annotations

import math
import struct
import sys
import time
from pathlib import Path

from firmware_model import ServoNode
from firmware_model.cia402 import state_from_statusword
from firmware_model.drive import JointStatus
from firmware_model.segments import (
    InertiaControl,
    InertiaSegment,
    LocationSegment,
    encode_inertia_table,
    encode_location_table,
)
from hal_hil.cli_args import ArgumentParser
from hal_hil.run import job as run_job
from sim_bridge.rigid_joint import RigidJoint
from sim_bridge.virtual_link import VirtualLink

NODE_ID = 1
SYNC_US = 10_000


BITRATE = 1_000_000  # the frame-level link's, for the bus load in the summary


def run(gravity: float, candump: str | None, out: Path | None = None,
        plots: bool = True) -> int:
    folder = run_job.start(out, "drive-demo")
    t0 = time.monotonic()
    joint = RigidJoint(inertia=0.5, damping=0.5, gravity_torque=gravity)
    node = ServoNode(NODE_ID, joint)
    link = VirtualLink([node], joint.step)
    master = link.add_master(NODE_ID)
    link.power_on()
    link.run(ticks=1)
    print(f"node {NODE_ID}: boot-up seen, NMT pre-operational, "
          f"device type 0x{master.sdo[0x1000].raw:08X}")

    vias = [0.0, 0.6, 1.1, 0.4]
    durations = [600, 500, 700]
    table = [LocationSegment.rest_to_rest(a, b, ms, tag) for tag, (a, b, ms) in
             enumerate(zip(vias, vias[1:], durations, strict=False), 1)]
    inertia = [InertiaSegment(0.0, joint.inertia, gravity * (math.sin(b) - math.sin(a)),
                              gravity * math.sin(a), ms, InertiaControl.DRIVE)
               for a, b, ms in zip(vias, vias[1:], durations, strict=False)]
    master.sdo[0x2100].raw = encode_location_table(table)
    master.sdo[0x2200].raw = encode_inertia_table(inertia)
    print(f"downloaded {master.sdo[0x2101].raw} location and {master.sdo[0x2201].raw} inertia "
          f"segments by SDO ({len(link.frames)} frames so far)")
    master.sdo[0x1017].raw = 100
    master.sdo[0x6060].raw = -1
    link.deliver(0x000, bytes([0x01, NODE_ID]))
    for cw in (0x06, 0x07, 0x0F):
        master.sdo[0x6040].raw = cw
        link.run(ticks=1)
        sw = master.sdo[0x6041].raw
        print(f"controlword 0x{cw:04X} -> statusword 0x{sw:04X} "
              f"({state_from_statusword(sw).name})")
    link.run(0.1, sync_period_us=SYNC_US)  # brake release delay
    master.sdo[0x2300].raw = 1
    last_status = -1
    last_tag = 0
    for _ in range(400):
        link.run(SYNC_US * 1e-6, sync_period_us=SYNC_US)
        status = master.sdo[0x2310].raw
        tag = master.sdo[0x2312].raw
        if status != last_status or tag != last_tag:
            names = "|".join(f.name for f in JointStatus if status & f) or "-"
            print(f"t={link.now_us / 1e6:6.3f} s  joint status {names:<20} THEN {tag}  "
                  f"q={joint.q:+.4f} rad")
            last_status, last_tag = status, tag
        if status & (JointStatus.TERMINATED | JointStatus.ERROR | JointStatus.STOPPED) \
                and master.sdo[0x2600][3].raw == 0:
            break
    rest = master.sdo[0x2313].raw
    brake = struct.unpack("<I", master.sdo.upload(0x60FE, 1))[0] & 1
    print(f"resting point {rest:+.4f} rad (target {vias[-1]:+.4f}), brake "
          f"{'applied' if brake else 'released'}, {len(link.frames)} frames on the bus")
    ok = bool(status & JointStatus.TERMINATED) and brake and abs(rest - vias[-1]) < 0.005
    link.write_candump(folder / run_job.LOG_NAME)
    facts = {"gravity_nm": gravity, "vias": vias, "durations_ms": durations,
             "joint_status": "|".join(f.name for f in JointStatus if status & f) or "-",
             "resting_point": round(rest, 6), "target": vias[-1],
             "brake": "applied" if brake else "released"}
    run_job.finish(folder, "hal-drive-demo", exit_status=0 if ok else 1, bitrate=BITRATE,
                   facts=facts, wall_s=time.monotonic() - t0, simulated_s=link.now_us * 1e-6,
                   plots=plots, copy_log_to=candump)
    if candump:
        print(f"candump log written to {candump}")
    print(f"run folder: {folder}")
    return 0 if ok else 1


def main(argv: list[str] | None = None) -> int:
    ap = ArgumentParser(prog="hal-drive-demo", description=__doc__.splitlines()[0])
    ap.add_argument("--gravity", type=float, default=6.0, help="m g l of the joint, N m")
    ap.add_argument("--candump", metavar="FILE", help="also copy the run's candump log here")
    ap.add_argument("--out", type=Path, help="run folder (default runs/drive-demo-<timestamp>)")
    ap.add_argument("--no-plots", action="store_true", help="leave bus_load.png out")
    args = ap.parse_args(argv)
    if not math.isfinite(args.gravity) or abs(args.gravity) > 25.0:
        ap.exit(2, "hal-drive-demo: --gravity must be finite and within +-25 N m "
                   "(the drive's torque limit is 30 N m)\n")
    return run(args.gravity, args.candump, args.out, not args.no_plots)


if __name__ == "__main__":
    sys.exit(main())
