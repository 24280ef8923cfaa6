"""Benchmark of one simulated drive node (issue 2).

Figures, as JSON on stdout:
* tick_us: the node's cost per servo tick (CSP, Operation enabled, holding), i.e. the time of
  node.tick() + joint.step() minus joint.step() alone, both measured in this run;
* sync_cycle_us: one SYNC cycle on the bus side in CSP: an RPDO (target + torque offset, latched)
  and the SYNC that applies it and sends TPDO1 (statusword, position, mode);
* segment_download: SDO segmented download of a 50-segment location table through canopen's
  own SDO client: frames both ways, bytes, wall time, and the time those frames take on a
  1 Mbit/s bus (exact stuffed lengths) against the payload's minimum frame count.

Run:  python bench/bench_node.py  [--repeat 7]
"""

from __future__ import annotations

import argparse
import json
import statistics
import struct
import time

from firmware_model import ServoNode
from firmware_model.segments import LocationSegment, encode_location_table
from hal_hil.can_timing import frame_bits, payload_minimum_frames
from sim_bridge.rigid_joint import RigidJoint
from sim_bridge.virtual_link import VirtualLink

NODE = 3


def enabled_node() -> tuple[ServoNode, RigidJoint, list]:
    joint = RigidJoint(gravity_torque=3.0)
    sent: list = []
    node = ServoNode(NODE, joint, lambda c, d: sent.append((c, d)))
    node.power_on()
    node.tick()
    node.on_frame(0x000, bytes([0x01, NODE]))
    sdo = 0x600 + NODE
    node.on_frame(sdo, bytes([0x2F, 0x60, 0x60, 0, 8, 0, 0, 0]))
    for cw in (0x06, 0x07, 0x0F):
        node.on_frame(sdo, bytes([0x2B, 0x40, 0x60, 0, cw, 0, 0, 0]))
        node.tick()
    for _ in range(200):
        node.tick()
        joint.step(0.001)
    return node, joint, sent


def bench_tick(n: int) -> tuple[float, float]:
    node, joint, _sent = enabled_node()
    t0 = time.perf_counter()
    for _ in range(n):
        node.tick()
        joint.step(0.001)
    both = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(n):
        joint.step(0.001)
    plant = time.perf_counter() - t0
    return (both - plant) / n * 1e6, plant / n * 1e6


def bench_sync(n: int) -> float:
    node, _joint, sent = enabled_node()
    rpdo = struct.pack("<ih", 1000, 0)
    t0 = time.perf_counter()
    for _ in range(n):
        node.on_frame(0x300 + NODE, rpdo)
        node.on_frame(0x080, b"")
    elapsed = time.perf_counter() - t0
    assert sent[-1][0] == 0x180 + NODE
    return elapsed / n * 1e6


def bench_download(segments: int, block: bool = False) -> dict:
    joint = RigidJoint()
    node = ServoNode(NODE, joint)
    link = VirtualLink([node], joint.step)
    master = link.add_master(NODE)
    link.power_on()
    table = encode_location_table(
        [LocationSegment((0.0, 0.0, 0.0, 0.0, 0.01 * i, 0.001 * i), 100, i) for i in
         range(segments)])
    mark = len(link.frames)
    t0 = time.perf_counter()
    if block:
        with master.sdo.open(0x2100, 0, "wb", size=len(table), block_transfer=True) as f:
            f.write(table)
    else:
        master.sdo[0x2100].raw = table
    wall = time.perf_counter() - t0
    frames = link.frames[mark:]
    assert master.sdo[0x2101].raw == segments
    bits = sum(frame_bits(c, d) for _, c, d in frames)
    minimum = payload_minimum_frames(len(table))
    return {
        "transfer": "block" if block else "segmented",
        "segments": segments,
        "payload_bytes": len(table),
        "frames": len(frames),
        "frames_to_node": sum(1 for _, c, _ in frames if c == 0x600 + NODE),
        "frames_from_node": sum(1 for _, c, _ in frames if c == 0x580 + NODE),
        "payload_minimum_frames": minimum,
        "frames_over_minimum": round(len(frames) / minimum, 2),
        "bus_time_ms_at_1mbit": round(bits / 1e6 * 1e3, 3),
        "payload_minimum_bus_time_ms_at_1mbit": round(
            minimum * frame_bits(0x600 + NODE, bytes(8)) / 1e6 * 1e3, 3),
        "wall_ms": round(wall * 1e3, 2),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--ticks", type=int, default=20_000)
    args = ap.parse_args()
    ticks = [bench_tick(args.ticks) for _ in range(args.repeat)]
    syncs = [bench_sync(args.ticks // 4) for _ in range(args.repeat)]
    out = {
        "benchmark": "firmware_model node",
        "repeat": args.repeat,
        "tick_us_median": round(statistics.median(t for t, _ in ticks), 2),
        "tick_us_min": round(min(t for t, _ in ticks), 2),
        "rigid_joint_step_us_median": round(statistics.median(p for _, p in ticks), 2),
        "sync_cycle_us_median": round(statistics.median(syncs), 2),
        "sync_cycle_us_min": round(min(syncs), 2),
        "segment_download": bench_download(50),
        "segment_download_block": bench_download(50, block=True),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
