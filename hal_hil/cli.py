"""``hal-hil``: the host runs a move on the robot.

    hal-hil                                   # embedded default: simulated arm, virtual time
    hal-hil --mode segments --candump run.log
    hal-hil --interface socketcan --channel vcan0   # real drives, or hal-sim on vcan0

It boots every drive (reset, boot-up, identity, PDO and heartbeat configuration, NMT start),
produces SYNC, prepares a GO table of two vias with THEN tags (tables, joint loading at the
vias, limit check), starts all joints as one device on one SYNC, waits for the device, and
terminates it (brakes applied, resting points). A bad argument, configuration or drive is
reported in one line with exit status 2; a move that ends in ERROR or STOPPED exits 1.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import can

from hal_hil.clock import HostTimeoutError, WallClock
from hal_hil.config import ConfigError, load_robot_config
from hal_hil.master import Master, MasterError
from hal_hil.motion import STARTED, TERMINATED, MotionRuntime, MoveError, go_from_here
from hal_hil.trajectory import TrajectoryError

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
NAMES = {0x01: "STARTED", 0x02: "RUNNING", 0x04: "TERMINATED", 0x08: "ERROR", 0x10: "STOPPED"}


def status_text(bits: int) -> str:
    return "|".join(n for b, n in NAMES.items() if bits & b) or "-"


def parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="hal-hil", description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=CONFIGS / "robot.yaml")
    ap.add_argument("--interface", help="override the config's bus interface")
    ap.add_argument("--channel", help="override the config's bus channel")
    ap.add_argument("--mode", choices=["csp", "segments"], help="drive mode for every joint")
    ap.add_argument("--candump", metavar="FILE", help="embedded: write the bus as candump -L")
    ap.add_argument("--duration", type=float, default=1.0, help="seconds per segment")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    logging.basicConfig(level=logging.WARNING, format="hal-hil: %(message)s")
    if not 0.1 <= args.duration <= 30.0:
        print("hal-hil: --duration must be 0.1..30 s", file=sys.stderr)
        return 2
    try:
        cfg = load_robot_config(args.config)
    except ConfigError as exc:
        print(f"hal-hil: {exc}", file=sys.stderr)
        return 2
    interface = args.interface or cfg.interface
    if args.mode or args.interface or args.channel:
        from dataclasses import replace

        joints = tuple(replace(j, mode=args.mode) if args.mode else j for j in cfg.joints)
        cfg = replace(cfg, interface=interface, channel=args.channel or cfg.channel,
                      joints=joints)
    embedded = None
    try:
        if interface == "inproc":
            from hal_hil.embedded import EmbeddedRobot

            embedded = EmbeddedRobot(args.config, candump=args.candump, with_master=False)
            bus, clock = embedded.arm.host_bus, embedded.clock
        else:
            bus = can.Bus(interface=interface, channel=cfg.channel, bitrate=cfg.bitrate)
            clock = WallClock()
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        print(f"hal-hil: cannot open {interface} channel {cfg.channel}: {exc}",
              file=sys.stderr)
        return 2
    master = Master(cfg, bus, clock)
    try:
        return run(cfg, master, clock, args.duration)
    except (MasterError, MoveError, TrajectoryError, HostTimeoutError) as exc:
        print(f"hal-hil: {exc}", file=sys.stderr)
        return 2
    finally:
        master.close()
        if embedded is not None:
            embedded.arm.close()
        else:
            bus.shutdown()


def run(cfg, master: Master, clock, duration: float) -> int:
    rt = MotionRuntime.running(master, settle_s=0.1)
    names = rt.names
    offsets = [[0.3, 0.2, 0.1, 0.4, -0.3, 0.5], [0.6, 0.4, 0.25, 0.8, -0.6, 1.0]]
    go = go_from_here(rt.positions(), [off[:len(names)] for off in offsets],
                      round(duration * 1000))
    move = rt.prepare_move(go)
    print(f"booted {len(master.joints)} drives; move of {len(go.vias)} segments prepared "
          f"({', '.join(sorted({j.mode for j in cfg.joints}))})")
    device = rt.start_move(move, (1 << len(names)) - 1)
    print(f"device of {device.jcount} joints started on SYNC {device.start_sync}")
    rt.wait(device, move.duration_s + 5.0)
    status = device.status()
    rest = rt.terminate(device)
    print(f"{'joint':<16}{'status':<20}{'goal':>9}{'resting':>10}")
    for name, goal in zip(names, go.vias[-1].positions, strict=True):
        print(f"{name:<16}{status_text(status[name]):<20}{goal:>9.4f}{rest[name]:>10.4f}")
    if device.stopped_by:
        print(f"device stopped: {device.stopped_by}")
    return 0 if all(s == STARTED | TERMINATED for s in status.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
