"""``hal-arm-demo``: the six-axis arm on its six simulated drives, embedded, in virtual time.

The project's main job on the embedded default until the host runtime (hal_hil) lands: a small
master on the in-process bus boots the rack, puts every drive in cyclic synchronous position
through the CiA 402 state machine (SDO), streams a quintic move of all six joints by RPDO at
each SYNC, reads the positions back from the TPDOs, then quick-stops and disables so every
brake closes, and reports the tracking error per joint.

    hal-arm-demo [--sync-ms 10] [--duration 2.0] [--out DIR] [--no-plots] [--candump run.log]
                 [--config rack.yaml]

It writes a run folder (docs/run-folder.md, "jobs"): ``runs/arm-demo-<timestamp>/`` or
``--out DIR``, with the candump log, ``summary.json`` / ``summary.txt`` and ``bus_load.png``.
"""

from __future__ import annotations

import math
import struct
import sys
import time
from pathlib import Path

import can
import canopen
import numpy as np

from firmware_model.cia402 import state_from_statusword
from firmware_model.segments import LocationSegment
from hal_hil.cli_args import ArgumentParser
from hal_hil.run import job as run_job
from sim_bridge.config import ConfigError
from sim_bridge.embedded import DEFAULT_CONFIG, EmbeddedArm


class CspStreamer:
    """A minimal CSP master on an embedded arm: canopen's SDO client for configuration,
    raw RPDO2/SYNC frames for the stream, each drive by its own profile's EDS (RPDO2 is the
    target position, padded with a zero torque offset where the default mapping has one).
    (The real master is hal_hil's.)"""

    def __init__(self, arm: EmbeddedArm, sync_us: int = 10_000) -> None:
        self.arm = arm
        self.sync_us = sync_us
        self.net = canopen.Network(arm.host_bus)
        arm.host_bus.add_listener(
            lambda m: self.net.notify(m.arbitration_id, m.data, m.timestamp))
        self.nodes = [self.net.add_node(canopen.RemoteNode(n.id, str(n.profile.eds)))
                      for n in arm.nodes]
        self.cpu = [n.drive.params.counts_per_unit for n in arm.nodes]
        for n in arm.nodes:
            n.pdo.compile()
        self._rpdo2_pad = [bytes(n.pdo.rpdos[1].size - 4) for n in arm.nodes]
        self.feedback: dict[int, int] = {}
        arm.host_bus.add_listener(self._tpdo)

    def _tpdo(self, m: can.Message) -> None:
        if 0x181 <= m.arbitration_id <= 0x1FF and len(m.data) == 7:
            self.feedback[m.arbitration_id - 0x180] = struct.unpack_from("<HiB", m.data)[1]

    def send(self, can_id: int, data: bytes) -> None:
        self.arm.host_bus.send(can.Message(arbitration_id=can_id, data=data,
                                           is_extended_id=False))

    def statuswords(self) -> list[int]:
        return [n.sdo[0x6041].raw for n in self.nodes]

    def enable_csp(self) -> None:
        self.net.nmt.state = "OPERATIONAL"
        for n in self.nodes:
            n.sdo[0x6060].raw = 8
            n.sdo[0x607A].raw = n.sdo[0x6064].raw
            n.sdo[0x1006].raw = self.sync_us
        for cw in (0x06, 0x07, 0x0F):
            for n in self.nodes:
                n.sdo[0x6040].raw = cw

    def cycle(self, targets) -> None:
        """One SYNC period: targets by RPDO2 (latched by the drives), SYNC, the period runs."""
        for n, q, cpu, pad in zip(self.nodes, targets, self.cpu, self._rpdo2_pad, strict=True):
            self.send(0x300 + n.id, struct.pack("<i", round(q * cpu)) + pad)
        self.send(0x080, b"")
        self.arm.run_for(self.sync_us * 1e-6)

    def measured(self) -> np.ndarray:
        return np.array([self.feedback.get(n.id, 0) / c for n, c in
                         zip(self.nodes, self.cpu, strict=True)])


def quintic(q0: float, q1: float, s: float) -> float:
    """The rest-to-rest quintic from q0 to q1 at normalised time s (held outside [0, 1])."""
    return float(LocationSegment.rest_to_rest(q0, q1, 1).position(min(max(s, 0.0), 1.0)))


def run(sync_ms: float, duration: float, candump: str | None,
        config: str | Path = DEFAULT_CONFIG, out: Path | None = None,
        plots: bool = True) -> int:
    folder = run_job.start(out, "arm-demo")
    t0 = time.monotonic()
    with EmbeddedArm(config, candump=folder / run_job.LOG_NAME) as arm:
        master = CspStreamer(arm, round(sync_ms * 1000))
        names = [j.name for j in arm.config.joints]
        print(f"rack: {len(arm.nodes)} drives booted, "
              f"{', '.join(f'{n.id}={nm}' for n, nm in zip(arm.nodes, names, strict=True))}")
        master.enable_csp()
        hold = list(arm.plant.qpos)
        for _ in range(max(1, round(0.1 / (sync_ms * 1e-3)))):  # the brakes open
            master.cycle(hold)
        states = {state_from_statusword(sw).name for sw in master.statuswords()}
        print(f"all drives: {', '.join(sorted(states))}, brakes open")
        q0 = arm.plant.qpos.copy()
        q1 = q0 + np.array([0.6, 0.4, 0.25, 0.8, -0.6, 1.0])
        worst = np.zeros(len(q0))
        steps = round(duration / (sync_ms * 1e-3))
        for k in range(steps + round(0.3 / (sync_ms * 1e-3))):
            t = k * sync_ms * 1e-3
            target = [quintic(a, b, t / duration) for a, b in zip(q0, q1, strict=True)]
            master.cycle(target)
            worst = np.maximum(worst, np.abs(master.measured() - np.array(target)))
        final = master.measured() - q1
        for cw in (0x02, 0x00):  # quick stop, then disable voltage: brakes close
            for n in master.nodes:
                n.sdo[0x6040].raw = cw
            for _ in range(round(0.3 / (sync_ms * 1e-3))):  # SYNC goes on meanwhile
                master.cycle(list(q1))
        braked = sum(n.drive.brake.is_closed for n in arm.nodes)
        print(f"{'joint':<16}{'target':>10}{'reached':>10}{'max err':>10}")
        for nm, a, e, w in zip(names, q1, final, worst, strict=True):
            print(f"{nm:<16}{a:>10.4f}{a + e:>10.4f}{w:>10.4f}")
        print(f"{braked} of {len(arm.nodes)} brakes applied; "
              f"{arm.wire.frames_delivered} frames, bus load {arm.wire.bus_load():.1%} "
              f"at {arm.config.bitrate // 1000} kbit/s")
        rc = 0 if braked == len(arm.nodes) and np.abs(final).max() < 0.005 else 1
        simulated = arm.wire.now_ns * 1e-9
    facts = {"config": str(config), "sync_ms": sync_ms, "duration_s": duration,
             "joints": [{"name": nm, "target": round(float(a), 6),
                         "reached": round(float(a + e), 6), "max_error": round(float(w), 6)}
                        for nm, a, e, w in zip(names, q1, final, worst, strict=True)],
             "brakes_applied": int(braked)}
    run_job.finish(folder, "hal-arm-demo", exit_status=rc, bitrate=arm.config.bitrate,
                   facts=facts, wall_s=time.monotonic() - t0, simulated_s=simulated,
                   plots=plots, copy_log_to=candump)
    if candump:
        print(f"candump log written to {candump}")
    print(f"run folder: {folder}")
    return rc


def main(argv: list[str] | None = None) -> int:
    ap = ArgumentParser(prog="hal-arm-demo", description=__doc__.splitlines()[0])
    ap.add_argument("--sync-ms", type=float, default=10.0, help="SYNC period (ms)")
    ap.add_argument("--duration", type=float, default=2.0, help="move duration (s)")
    ap.add_argument("--candump", metavar="FILE", help="also copy the run's candump log here")
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="rack YAML")
    ap.add_argument("--out", type=Path, help="run folder (default runs/arm-demo-<timestamp>)")
    ap.add_argument("--no-plots", action="store_true", help="leave bus_load.png out")
    args = ap.parse_args(argv)
    if not (1.0 <= args.sync_ms <= 100.0 and float(args.sync_ms).is_integer()):
        ap.exit(2, "hal-arm-demo: --sync-ms must be a whole number of ms from 1 to 100\n")
    if not (math.isfinite(args.duration) and 0.2 <= args.duration <= 60.0):
        ap.exit(2, "hal-arm-demo: --duration must be 0.2..60 s\n")
    try:
        return run(args.sync_ms, args.duration, args.candump, args.config, args.out,
                   not args.no_plots)
    except ConfigError as exc:
        ap.exit(2, f"hal-arm-demo: {exc}\n")


if __name__ == "__main__":
    sys.exit(main())
