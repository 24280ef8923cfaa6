"""Benchmark of the rack (issue 3): real-time factor in virtual time, raw physics, memory, load.

Six joints of the Stanford arm (configs/stanford_arm.yaml), 1 kHz servo and physics, every node
in cyclic synchronous position and Operation enabled, on the in-process bus at 1 Mbit/s. The
"host" is lean on purpose (it is not what is measured): a SYNC timer and, per SYNC, one RPDO2
(target position + torque offset) per node, built from a sine per joint.

For each SYNC period (10 ms and 1 ms) it reports the real-time factor (simulated s per wall s),
the bus load the in-process bus measured, and frames per SYNC; in the same run it measures the
bare ``mj_step`` rate of the same model (as a real-time factor), so the rack's overhead over the
physics is a ratio of two numbers taken side by side. Peak memory is the process's max RSS.

The build (compiled by tools/compile.py, or plain Python) is the one this checkout runs and is
named in the output; ``--pure-too`` also runs each repeat as plain Python in a child process
(HAL_HIL_PURE=1), interleaved, and reports the compiled build's speed-up per case.

Run:  python bench/bench_rack.py [--seconds 5] [--repeat 3] [--pure-too]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import resource
import statistics
import struct
import subprocess
import sys
import time
from pathlib import Path

import can
import mujoco

from hal_hil.compiled import PURE_ENV, build_name
from sim_bridge.config import load_rack_config
from sim_bridge.inproc_bus import remove_channel
from sim_bridge.rack import Rack

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "stanford_arm.yaml"
_names = itertools.count()


def enabled_rack(sync_us: int, fitted: bool) -> tuple[Rack, can.BusABC]:
    cfg = load_rack_config(CONFIG)
    name = f"bench-{next(_names)}"
    rack_bus = can.Bus(interface="inproc", channel=name)
    wire = rack_bus.wire
    rack = Rack(cfg, rack_bus, lambda: wire.now_ns // 1000)
    rack_bus.add_listener(rack.on_message)
    rack.attach_virtual(wire)
    host = can.Bus(interface="inproc", channel=name)
    host.add_listener(lambda m: None)
    rack.power_on()

    def sdo_write(node: int, index: int, sub: int, value: int, size: int) -> None:
        cmd = {1: 0x2F, 2: 0x2B, 4: 0x23}[size]
        data = struct.pack("<BHB", cmd, index, sub) + (value & 0xFFFFFFFF).to_bytes(4, "little")
        host.send(can.Message(arbitration_id=0x600 + node, data=data, is_extended_id=False))

    if fitted:  # what fits 1 Mbit/s at 1 ms: 4-byte targets, feedback every 2nd SYNC
        for n in rack.nodes:
            sdo_write(n.id, 0x1401, 1, 0x80000300 + n.id, 4)
            sdo_write(n.id, 0x1601, 0, 0, 1)
            sdo_write(n.id, 0x1601, 0, 1, 1)
            sdo_write(n.id, 0x1401, 1, 0x300 + n.id, 4)
            sdo_write(n.id, 0x1800, 2, 2, 1)
    host.send(can.Message(arbitration_id=0, data=bytes([1, 0]), is_extended_id=False))
    for n in rack.nodes:
        sdo_write(n.id, 0x6060, 0, 8, 1)
        sdo_write(n.id, 0x607A, 0, struct.unpack("<i", n.store.get_data(0x6064, 0))[0], 4)
        sdo_write(n.id, 0x1006, 0, sync_us, 4)
    for cw in (0x06, 0x07, 0x0F):
        for n in rack.nodes:
            sdo_write(n.id, 0x6040, 0, cw, 2)
    return rack, host


def run_case(sync_us: int, seconds: float, fitted: bool = False, profiler=None) -> dict:
    """One case; ``profiler`` (a cProfile.Profile, for bench/profile_rack.py) is enabled for
    the measured part only."""
    rack, host = enabled_rack(sync_us, fitted)
    wire = host.wire
    counts = [n.drive.params.counts_per_unit for n in rack.nodes]
    base = [n.drive.position for n in rack.nodes]
    k = [0]

    # the host's part is kept lean (precompiled packing, no context manager per frame): what
    # it costs is counted in the real-time factor but is not the rack's
    rpdo2 = struct.Struct("<i" if fitted else "<ih").pack
    pad = () if fitted else (0,)
    cob_ids = [0x300 + n.id for n in rack.nodes]
    send, message, sin, two_pi = host.send, can.Message, math.sin, 2 * math.pi

    def sync() -> None:
        t = k[0] * sync_us * 1e-6
        k[0] += 1
        try:  # noqa: SIM105 (not contextlib.suppress: a context manager per frame)
            send(message(arbitration_id=0x080, data=b"", is_extended_id=False))
        except can.CanError:  # saturated bus: transmit queue full
            pass
        for i, cob_id in enumerate(cob_ids):
            target = base[i] + 0.05 * sin(two_pi * 0.5 * t + i)
            try:  # noqa: SIM105
                send(message(arbitration_id=cob_id, is_extended_id=False,
                             data=rpdo2(round(target * counts[i]), *pad)))
            except can.CanError:
                pass

    wire.call_every(sync_us * 1000, sync)
    wire.run_for(0.2)  # brakes open, motion under way
    frames0, syncs0 = wire.frames_delivered, rack.syncs
    wire.reset_load()
    if profiler is not None:
        profiler.enable()
    t0 = time.perf_counter()
    wire.run_for(seconds)
    wall = time.perf_counter() - t0
    if profiler is not None:
        profiler.disable()
    out = {
        "sync_period_ms": sync_us / 1000,
        "pdo_layout": "fitted (RPDO2 = 0x607A only, TPDO1 every 2nd SYNC)" if fitted
        else "EDS default (RPDO2 0x607A+0x60B2, TPDO1 0x6041+0x6064+0x6061 every SYNC)",
        "real_time_factor": round(seconds / wall, 2),
        "bus_load_1mbit": round(wire.bus_load(), 4),
        "offered_load_1mbit": round(wire.offered_load(), 4),
        "frames_refused_tx_full": wire.frames_refused,
        "frames_per_sync": round((wire.frames_delivered - frames0) / (rack.syncs - syncs0), 2),
        "syncs_seen_by_rack_per_s": round((rack.syncs - syncs0) / seconds, 1),
        "rack_send_errors": rack.send_errors,
        "states": sorted({n.drive.sm.state.name for n in rack.nodes}),
    }
    host.shutdown()
    rack.bus.shutdown()
    remove_channel(wire.name)
    return out


def bare_mj_step(seconds: float, rack: Path = CONFIG) -> float:
    """Real-time factor of bare ``mj_step`` on the rack's model: what this machine gives now."""
    cfg = load_rack_config(rack)
    model = mujoco.MjModel.from_xml_path(str(cfg.model))
    data = mujoco.MjData(model)
    n = round(seconds / model.opt.timestep)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return seconds / (time.perf_counter() - t0)


CASES = ((10_000, False), (1_000, False), (1_000, True))


def _pure_repeat(seconds: float) -> dict:
    """One repeat of every case as plain Python: this script in a child with HAL_HIL_PURE=1."""
    proc = subprocess.run([sys.executable, __file__, "--seconds", str(seconds), "--repeat", "1"],
                          env={**os.environ, PURE_ENV: "1"}, capture_output=True, text=True,
                          check=True)
    return json.loads(proc.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per case")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--pure-too", action="store_true",
                    help="each repeat also runs every case as plain Python (HAL_HIL_PURE=1, a "
                         "child process), interleaved: reports the compiled build's speed-up")
    args = ap.parse_args()
    cases: dict[tuple[int, bool], list[dict]] = {}
    bare, pure = [], []
    for _ in range(args.repeat):
        bare.append(bare_mj_step(args.seconds))
        for sync_us, fitted in CASES:
            cases.setdefault((sync_us, fitted), []).append(
                run_case(sync_us, args.seconds, fitted))
        if args.pure_too:
            pure.append(_pure_repeat(args.seconds))
    bare_rtf = statistics.median(bare)
    out = {"benchmark": "rack in virtual time, 6 joints, 1 kHz servo and physics",
           "build": build_name(),
           "repeat": args.repeat, "simulated_s_per_case": args.seconds,
           "bare_mj_step_real_time_factor": round(bare_rtf, 1), "cases": []}
    for i, runs in enumerate(cases.values()):
        rtf = statistics.median(r["real_time_factor"] for r in runs)
        best = dict(runs[0])
        best["real_time_factor"] = rtf
        best["overhead_vs_bare_physics"] = round(bare_rtf / rtf, 2)
        if pure:
            pure_rtf = statistics.median(p["cases"][i]["real_time_factor"] for p in pure)
            best["plain_python_real_time_factor"] = pure_rtf
            best["speed_up_over_plain_python"] = round(rtf / pure_rtf, 2)
        out["cases"].append(best)
    out["peak_rss_mib"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
