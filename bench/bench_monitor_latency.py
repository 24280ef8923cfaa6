"""Monitor latency (issue 12): a hardware on-monitor in the drive against a software monitor on
the host, the same guarded move on the embedded arm in virtual time, in one run.

The move takes j1_waist from where it is to +0.4 rad in 1 s (10 ms SYNC, 1 kHz servo); the
condition is the waist past start + 0.2 rad; the reaction is a quick stop of the waist.

* Software: bench/bench_runtime.py's case. A wait-type monitor ``THETA(j1_waist) > limit``
  checked at servo level at each SYNC, the quick stop sent by the host.
* Hardware: the same move, the drive's monitor 0 (0x2800: 0x6064 above the limit in counts,
  action quick stop) enabled by 0x2810 before the move. The drive checks it after every servo
  step, and its EMCY 0xFF20 carries the position it tripped at.

Reported: SYNC periods from the SYNC at which the plant was past the threshold to Quick stop
active in the drive (software); the position past the threshold when the drive tripped, in
counts, ticks of travel at the waist's speed there, and radians (hardware); the plant's peak
past the threshold after the stop, both ways (the stop's distance follows from the latency).

Run:  python bench/bench_monitor_latency.py
"""

from __future__ import annotations

import json
import struct
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.bench_runtime import monitor_latency, num
from hal_hil import cia402, drive_sdo
from hal_hil.embedded import EmbeddedRobot
from hal_hil.motion import MotionRuntime
from hal_hil.runtime.code import Builder, MoveSpec, ViaSpec
from hal_hil.runtime.program import ProgramRuntime

SYNC_COB, EMCY_1 = 0x080, 0x081


def hardware_latency() -> dict:
    w0 = time.perf_counter()
    with EmbeddedRobot() as robot:
        arm = robot.arm
        plant = arm.plant
        qadr = int(plant.model.jnt_qposadr[plant.joint_ids[0]])
        syncs: list[tuple[int, float, str]] = []  # (ns, plant j1, drive state) per SYNC
        trips: list[tuple[int, int, int]] = []  # (SYNCs so far, monitor, counts at the trip)

        def on_frame(msg) -> None:
            if msg.arbitration_id == SYNC_COB:
                syncs.append((arm.wire.now_ns, float(plant.data.qpos[qadr]),
                              arm.nodes[0].drive.sm.state.name))
            elif msg.arbitration_id == EMCY_1 and len(msg.data) == 8:
                code, _reg, n, value = struct.unpack("<HBBi", bytes(msg.data))
                if code & 0xFFF0 == 0xFF20:
                    trips.append((len(syncs), n, value))

        arm.wire.monitors.append(on_frame)
        rt = MotionRuntime.running(robot.master)
        with rt:
            start = rt.positions()[0]
            limit = start + 0.2
            link = next(lk for lk in robot.master.joints.values() if lk.cfg.name == "j1_waist")
            cpu = link.cfg.counts_per_unit
            for sub, value in ((1, 0x6064), (2, 1), (3, round(limit * cpu)), (4, 2)):
                drive_sdo.write(link, 0x2800, sub, value)
            drive_sdo.write(link, 0x2810, 0, 1)
            b = Builder("bench_hw_monitor.al")
            b.group("waist", ("j1_waist",))
            m = b.move(MoveSpec("waist", (ViaSpec((num(start + 0.4),)),), num(1.0)))
            b.emit("PREPARE_MOVE", m, pos=(1, 1))
            b.emit("START_MOVE", m, pos=(1, 1))
            b.emit("WAIT", pos=(1, 1))
            b.emit("TERMINATE", pos=(2, 1))
            first = len(syncs) + 1
            ProgramRuntime(b.build(), rt, out=lambda _line: None).run()
            state = cia402.state_of(link.statusword)
        wall = time.perf_counter() - w0
    cross = next(n for n in range(first, len(syncs) + 1) if syncs[n - 1][1] > limit)
    (t0, q0, _), (t1, q1, _) = syncs[cross - 2], syncs[cross - 1]
    speed = (q1 - q0) / ((t1 - t0) * 1e-9)  # rad/s over the SYNC period of the crossing
    after_sync, number, counts = trips[0]
    past = counts - round(limit * cpu)
    qsa = next(n for n in range(first, len(syncs) + 1)
               if syncs[n - 1][2] == "QUICK_STOP_ACTIVE")
    peak = max(q for _, q, _ in syncs[first - 1:])
    return {
        "threshold_rad": round(limit, 6),
        "monitor": number,
        "tripped_at_counts_past_threshold": past,
        "tripped_at_rad_past_threshold": round(past / cpu, 9),
        "tripped_ticks_of_travel_past_threshold": round(past / cpu / (speed * 1e-3), 3),
        "plant_past_threshold_at_sync": cross,
        "emcy_after_sync": after_sync,
        "drive_quick_stop_active_by_sync": qsa,
        "quick_stop_latency_syncs": qsa - cross,
        "plant_overshoot_rad": round(peak - limit, 6),
        "host_saw_state_after_the_move": state.name,
        "wall_s": round(wall, 3),
    }


def main() -> None:
    software = monitor_latency()
    hardware = hardware_latency()
    keep = ("sync_period_ms", "threshold_rad", "plant_past_threshold_at_sync",
            "quick_stop_sent_after_sync", "quick_stop_latency_syncs",
            "drive_state_quick_stop_active_by_sync", "plant_overshoot_rad")
    print(json.dumps({
        "benchmark": "guarded move: hardware on-monitor in the drive against a software "
                     "monitor on the host (embedded arm, virtual time)",
        "software": {k: software[k] for k in keep},
        "hardware": hardware,
        "overshoot_software_over_hardware": round(
            software["plant_overshoot_rad"] / max(hardware["plant_overshoot_rad"], 1e-9), 2),
    }, indent=2))


if __name__ == "__main__":
    main()
