"""``hal-hil``: the host runs a move on the robot.

    hal-hil                                   # embedded default: simulated arm, virtual time
    hal-hil --mode segments --candump run.log
    hal-hil --interface socketcan --channel vcan0   # real drives, or hal-sim on vcan0

It boots every drive (reset, boot-up, identity, PDO and heartbeat configuration, NMT start),
produces SYNC, prepares a GO table of two vias with THEN tags (tables, joint loading at the
vias, limit check), starts all joints as one device on one SYNC, waits for the device, and
terminates it (brakes applied, resting points). Every way out (an error, an exception, SIGINT,
SIGTERM) first stops every drive the host enabled and sees it disabled.

Exit status (docs/connecting-a-drive.md): 0 done; 1 failed at run time; 2 refused before any
drive was enabled (one line: what and why); 130 / 143 stopped on SIGINT / SIGTERM.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from dataclasses import replace
from pathlib import Path

import can

from hal_hil.clock import HostTimeoutError, WallClock
from hal_hil.config import ConfigError, load_robot_config
from hal_hil.joint_drivers import status_text
from hal_hil.master import Master, MasterError
from hal_hil.motion import STARTED, TERMINATED, MotionRuntime, MoveError, go_from_here
from hal_hil.trajectory import TrajectoryError

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
EXIT_OK, EXIT_FAILED, EXIT_REFUSED = 0, 1, 2
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
USER_ERRORS = (MasterError, MoveError, TrajectoryError, HostTimeoutError)


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived: unwind (stopping every drive on the way) and exit 128 + n."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="hal-hil", description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=CONFIGS / "robot.yaml")
    ap.add_argument("--rack", type=Path, default=None,
                    help="embedded: the simulated rack's config (default: the stanford arm's)")
    ap.add_argument("--interface", help="override the config's bus interface")
    ap.add_argument("--channel", help="override the config's bus channel")
    ap.add_argument("--mode", choices=["csp", "segments"], help="drive mode for every joint")
    ap.add_argument("--candump", metavar="FILE", help="embedded: write the bus as candump -L")
    ap.add_argument("--duration", type=float, default=1.0, help="seconds per segment")
    ap.add_argument("--enable-timeout", type=float, default=MotionRuntime.enable_timeout_s,
                    metavar="S",
                    help="seconds to wait for the drives to enable and settle, or to close "
                         "their brakes")
    return ap.parse_args(argv)


def _raise_on_signal(signum: int, frame: object) -> None:
    # once unwinding has begun, a second signal must not cut the stopping short
    for s in EXIT_SIGNAL:
        signal.signal(s, signal.SIG_IGN)
    raise Interrupted(signum)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    logging.basicConfig(level=logging.WARNING, format="hal-hil: %(message)s")
    if not 0.1 <= args.duration <= 30.0:
        return _refuse("--duration must be 0.1..30 s")
    try:
        cfg = load_robot_config(args.config)
    except ConfigError as exc:
        return _refuse(str(exc))
    interface = args.interface or cfg.interface
    cfg = replace(cfg, interface=interface, channel=args.channel or cfg.channel,
                  joints=tuple(replace(j, mode=args.mode) if args.mode else j
                               for j in cfg.joints))
    previous = {s: signal.getsignal(s) for s in EXIT_SIGNAL}
    in_main = _in_main_thread()
    if in_main:
        for s in EXIT_SIGNAL:
            signal.signal(s, _raise_on_signal)
    try:
        return _main(args, cfg, interface)
    except Interrupted as exc:
        print(f"hal-hil: stopped by {exc}; every drive disabled", file=sys.stderr)
        return EXIT_SIGNAL[exc.signum]
    finally:
        if in_main:
            for s, h in previous.items():
                signal.signal(s, h)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _refuse(reason: str) -> int:
    print(f"hal-hil: {reason}", file=sys.stderr)
    return EXIT_REFUSED


def _main(args: argparse.Namespace, cfg, interface: str) -> int:
    embedded = None
    try:
        if interface == "inproc":
            from hal_hil.embedded import EmbeddedRobot

            kw = {"rack": args.rack} if args.rack else {}
            embedded = EmbeddedRobot(args.config, candump=args.candump, with_master=False,
                                     **kw)
            bus, clock = embedded.arm.host_bus, embedded.clock
        else:
            bus = can.Bus(interface=interface, channel=cfg.channel, bitrate=cfg.bitrate)
            clock = WallClock()
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        return _refuse(f"cannot open {interface} channel {cfg.channel}: {exc}")
    try:
        try:
            master = Master(cfg, bus, clock)
        except MasterError as exc:
            return _refuse(str(exc))
        with master:
            try:
                return run(cfg, master, args.duration, args.enable_timeout)
            except USER_ERRORS as exc:
                problems = master.stop_drives()
                enabled_any = bool(problems) or master.was_enabled
                print(f"hal-hil: {exc}", file=sys.stderr)
                return EXIT_FAILED if enabled_any else EXIT_REFUSED
    finally:
        if embedded is not None:
            embedded.arm.close()
        else:
            bus.shutdown()


def run(cfg, master: Master, duration: float, enable_timeout_s: float = 2.0) -> int:
    rt = MotionRuntime.running(master, settle_s=0.1)
    rt.enable_timeout_s = enable_timeout_s
    names = rt.names
    for note in master.notes:
        print(note)
    offsets = [[0.3, 0.2, 0.1, 0.4, -0.3, 0.5], [0.6, 0.4, 0.25, 0.8, -0.6, 1.0]]
    go = go_from_here(rt.positions(), [off[:len(names)] for off in offsets],
                      round(duration * 1000))
    move = rt.prepare_move(go)
    print(f"booted {len(master.joints)} drives; move of {len(go.vias)} segments prepared "
          f"({', '.join(sorted({j.mode for j in cfg.joints}))})", flush=True)
    device = rt.start_move(move, (1 << len(names)) - 1)
    print(f"device of {device.jcount} joints started on SYNC {device.start_sync}", flush=True)
    rt.wait(device, move.duration_s + 5.0)
    status = device.status()
    rest = rt.terminate(device, timeout_s=enable_timeout_s)
    print(f"{'joint':<16}{'status':<20}{'goal':>9}{'resting':>10}")
    for name, goal in zip(names, go.vias[-1].positions, strict=True):
        print(f"{name:<16}{status_text(status[name]):<20}{goal:>9.4f}{rest[name]:>10.4f}")
    if device.stopped_by:
        print(f"device stopped: {device.stopped_by}")
    for name, why in device.failures.items():
        print(f"{name}: {why}")
    return EXIT_OK if all(s == STARTED | TERMINATED for s in status.values()) else EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
