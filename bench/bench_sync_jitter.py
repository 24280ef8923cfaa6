"""SYNC jitter at 1 kHz in real time: hal_hil's producer against canopen's own, side by side.

Both send SYNC on python-can's ``virtual`` bus for the same time in the same run; a receiver
on a second bus collects the frames' send timestamps (python-can stamps them at send). The
figures are the period error |interval - 1 ms|: p50, p99, max, in microseconds. On SocketCAN
the host uses the kernel's broadcast manager instead (no user-space timing at all); this
measures the user-space path, which is what runs where there is no BCM.

Run:  python bench/bench_sync_jitter.py [--seconds 3]
"""

from __future__ import annotations

import argparse
import json
import time

import can
import canopen
import numpy as np

from hal_hil.clock import WallClock

PERIOD = 0.001


def collect(channel: str) -> tuple[can.BusABC, list[float]]:
    rx = can.Bus(interface="virtual", channel=channel)
    stamps: list[float] = []
    notifier = can.Notifier(rx, [lambda m: stamps.append(m.timestamp)
                                 if m.arbitration_id == 0x80 else None])
    rx._notifier = notifier  # keep it alive with the bus
    return rx, stamps


def stats(stamps: list[float]) -> dict:
    d = np.abs(np.diff(np.array(stamps)) - PERIOD) * 1e6
    return {"syncs": len(stamps), "p50_us": round(float(np.percentile(d, 50)), 1),
            "p99_us": round(float(np.percentile(d, 99)), 1), "max_us": round(float(d.max()), 1)}


def run_ours(seconds: float, spin: float) -> dict:
    rx, stamps = collect("jitter-ours")
    tx = can.Bus(interface="virtual", channel="jitter-ours")
    msg = can.Message(arbitration_id=0x80, data=b"", is_extended_id=False)
    cancel = WallClock(spin_s=spin).call_every(PERIOD, lambda: tx.send(msg))
    time.sleep(seconds)
    cancel()
    rx._notifier.stop()
    tx.shutdown()
    rx.shutdown()
    return stats(stamps)


def run_canopen(seconds: float) -> dict:
    rx, stamps = collect("jitter-canopen")
    net = canopen.Network()
    net.connect(interface="virtual", channel="jitter-canopen")
    net.sync.start(PERIOD)
    time.sleep(seconds)
    net.sync.stop()
    net.disconnect()
    rx._notifier.stop()
    rx.shutdown()
    return stats(stamps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args()
    ours = run_ours(args.seconds, 0.0003)  # the default: sleep, spin the last 0.3 ms
    spin = run_ours(args.seconds, PERIOD)  # spin the whole period (one core)
    theirs = run_canopen(args.seconds)
    out = {"benchmark": "SYNC period error at 1 kHz, real time, python-can virtual bus",
           "seconds_each": args.seconds, "hal_hil_default": ours, "hal_hil_full_spin": spin,
           "canopen_sync_producer": theirs,
           "p99_ratio_canopen_over_hal_hil_default": round(
               theirs["p99_us"] / max(ours["p99_us"], 0.1), 1),
           "p99_ratio_canopen_over_hal_hil_full_spin": round(
               theirs["p99_us"] / max(spin["p99_us"], 0.1), 1)}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
