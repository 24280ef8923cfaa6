"""``hal-hil``: the host runs a motion program on the robot.

    hal-hil                                   # the bundled example, embedded simulated arm
    hal-hil run configs/programs/two_groups.al --candump run.log
    hal-hil run PROGRAM --interface socketcan --channel vcan0   # hal-sim on vcan0, or drives
    hal-hil decode runs/via_then-*/candump.log                   # a log read as CANopen

The program is compiled first (a malformed one is refused, ``file:line:column: reason``, before
anything is on the bus); then the host boots every drive (reset, boot-up, identity, PDO and
heartbeat configuration, NMT start), produces SYNC and runs the program: each move is printed
as it starts and ends (status per joint), with what each monitor and THEN block did. Every way
out (an error, an exception, SIGINT, SIGTERM) first stops every drive the host enabled and sees
it disabled.

Exit status (docs/connecting-a-drive.md): 0 the program ran to its end (a STOP it asked for, by
a monitor or a statement, is part of that); 1 failed at run time (a move ended in ERROR, a drive
was lost, a program error while running); 2 refused before any drive was enabled (bad option,
config or program, EDS or identity mismatch: one line, what and why); 130 / 143 stopped on
SIGINT / SIGTERM.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import signal
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import can
from tqdm import tqdm

from hal_hil.candump import CandumpWriter
from hal_hil.cli_args import ArgumentParser
from hal_hil.clock import HostTimeoutError, WallClock
from hal_hil.config import ConfigError, load_robot_config
from hal_hil.language import CompileError, compile_file, robot_parts
from hal_hil.master import Master, MasterError
from hal_hil.motion import MotionRuntime, MoveError
from hal_hil.project import CONFIGS
from hal_hil.run import folder as run_folder
from hal_hil.run.recorder import Recorder
from hal_hil.runtime.code import Code
from hal_hil.runtime.expressions import ProgramError
from hal_hil.runtime.program import ProgramRuntime
from hal_hil.socket_buffer import deepen_receive_buffer
from hal_hil.trajectory import TrajectoryError

EXIT_OK, EXIT_FAILED, EXIT_REFUSED = 0, 1, 2
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
USER_ERRORS = (MasterError, MoveError, TrajectoryError, HostTimeoutError, ProgramError)
EXAMPLE = CONFIGS / "programs" / "via_then.al"  # what ``hal-hil`` alone runs


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived: unwind (stopping every drive on the way) and exit 128 + n."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def parse(argv: list[str] | None) -> argparse.Namespace:
    ap = ArgumentParser(prog="hal-hil", description=__doc__.splitlines()[0],
                                 usage="hal-hil [run PROGRAM] [options]")
    ap.add_argument("command", nargs="?", choices=["run"],
                    help="run PROGRAM (without: the bundled example, configs/programs/"
                         "via_then.al)")
    ap.add_argument("program", nargs="?", type=Path, help="a motion program (docs/language.md)")
    ap.add_argument("--config", type=Path, default=CONFIGS / "robot.yaml")
    ap.add_argument("--rack", type=Path, default=None,
                    help="embedded: the simulated rack's config (default: the stanford arm's)")
    ap.add_argument("--interface", help="override the config's bus interface")
    ap.add_argument("--channel", help="override the config's bus channel")
    ap.add_argument("--mode", choices=["csp", "segments"], help="drive mode for every joint")
    ap.add_argument("--out", type=Path, metavar="DIR",
                    help="the run folder (default runs/<program>-<timestamp>/)")
    ap.add_argument("--candump", metavar="FILE",
                    help="also copy the run's candump -L log here")
    ap.add_argument("--no-plots", action="store_true",
                    help="leave the PNG plots out of the run folder (they take a few seconds)")
    ap.add_argument("--timeout", type=float, default=600.0, metavar="S",
                    help="give up on a program still running after this long")
    ap.add_argument("--enable-timeout", type=float, default=MotionRuntime.enable_timeout_s,
                    metavar="S",
                    help="seconds to wait for the drives to enable and settle, or to close "
                         "their brakes")
    args = ap.parse_args(argv)
    if args.command is None:
        args.program = EXAMPLE
    elif args.program is None:
        ap.error("run needs a PROGRAM file")
    return args


def _raise_on_signal(signum: int, frame: object) -> None:
    # once unwinding has begun, a second signal must not cut the stopping short
    for s in EXIT_SIGNAL:
        signal.signal(s, signal.SIG_IGN)
    raise Interrupted(signum)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["decode"]:  # hal-hil decode LOG ...: docs/decode.md
        from hal_hil.decode.cli import main as decode

        return decode(argv[1:])
    args = parse(argv)
    logging.basicConfig(level=logging.WARNING, format="hal-hil: %(message)s")
    try:
        cfg = load_robot_config(args.config)
    except ConfigError as exc:
        return _refuse(str(exc))
    try:
        code = compile_file(args.program, cfg.joints, **robot_parts(cfg))
    except CompileError as exc:
        return _refuse(str(exc))
    except OSError as exc:
        return _refuse(f"cannot read {args.program}: {exc.strerror or exc}")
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
        return _main(args, cfg, interface, code)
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


def _main(args: argparse.Namespace, cfg, interface: str, code: Code) -> int:
    folder = run_folder.make(args.out, args.program)
    log_path = folder / run_folder.LOG_NAME
    embedded = capture = None
    t0 = time.monotonic()
    try:
        if interface == "inproc":
            from hal_hil.embedded import EmbeddedRobot

            kw = {"rack": args.rack} if args.rack else {}
            embedded = EmbeddedRobot(args.config, candump=log_path, with_master=False, **kw)
            bus, clock = embedded.arm.host_bus, embedded.clock
        else:
            bus = can.Bus(interface=interface, channel=cfg.channel, bitrate=cfg.bitrate)
            deepen_receive_buffer(bus)  # a stalled host must not lose TPDOs in the kernel
            clock = WallClock()
            capture = CandumpWriter(log_path, cfg.channel)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        return _refuse(f"cannot open {interface} channel {cfg.channel}: {exc}")
    state: dict = {}
    rc = EXIT_FAILED
    try:
        try:
            master = Master(cfg, bus, clock)
        except MasterError as exc:
            rc = _refuse(str(exc))
            return rc
        if capture is not None:  # what the master sends and receives, as candump would see it
            master.taps.append(capture)
        with master:
            try:
                rc = run(master, code, args.enable_timeout, args.timeout, state)
            except Interrupted as exc:
                rc = EXIT_SIGNAL[exc.signum]
                raise
            except USER_ERRORS as exc:
                problems = master.stop_drives()
                enabled_any = bool(problems) or master.was_enabled
                print(f"hal-hil: {exc}", file=sys.stderr)
                state.setdefault("error", str(exc))
                rc = EXIT_FAILED if enabled_any else EXIT_REFUSED
        return rc
    finally:
        virtual_s = clock.now() if embedded is not None else None
        if embedded is not None:
            embedded.arm.close()
        else:
            bus.shutdown()
            if capture is not None:
                capture.close()
        if "program" in state:
            _write_folder(folder, state, cfg, args, rc, time.monotonic() - t0, virtual_s)
        elif args.out is None:  # refused before the program began: leave nothing behind
            shutil.rmtree(folder, ignore_errors=True)


def _write_folder(folder: Path, state: dict, cfg, args: argparse.Namespace, rc: int,
                  wall_s: float, virtual_s: float | None) -> None:
    """Summary and plots beside the log; ``--candump`` gets a copy of the log."""
    from hal_hil.run import summary  # plots (matplotlib) only when asked for: seconds to import

    program, recorder = state["program"], state["recorder"]
    recorder.close()
    log_path = folder / run_folder.LOG_NAME
    bus = summary.read_log(log_path, cfg.bitrate)
    s = summary.summarise(program, recorder, bus, source=str(args.program),
                          config=str(args.config), exit_status=rc, wall_s=wall_s,
                          virtual_s=virtual_s)
    if "error" in state:
        s["failures"].append(state["error"])
    summary.write(folder, s)
    if not args.no_plots:
        from hal_hil.run import plots

        units = ["m" if j.prismatic else "rad" for j in cfg.joints]
        plots.write(folder, program, recorder, bus, units)
    if args.candump:
        shutil.copyfile(log_path, args.candump)
    print(f"run folder: {folder} (candump.log, summary.json, summary.txt"
          f"{'' if args.no_plots else ', plots'})")


def run(master: Master, code: Code, enable_timeout_s: float = 2.0,
        timeout_s: float = 600.0, state: dict | None = None) -> int:
    """Boot, run the program, say how each move ended; the exit status. ``state`` gets the
    program and its recorder (for the run folder)."""
    rt = MotionRuntime.running(master, settle_s=0.1)
    rt.enable_timeout_s = enable_timeout_s
    bar = tqdm(total=None, unit="s", desc="program time", delay=1.5, disable=None, leave=False,
               bar_format="{desc}: {n:.1f} s [{elapsed} wall]")
    say = bar.write if not bar.disable else (lambda text: print(text, flush=True))
    for note in master.notes:
        say(note)
    say(f"booted {len(master.joints)} drives; running {code.source}")
    recorder = Recorder(rt, progress=lambda t: bar.update(t - bar.n))
    program = ProgramRuntime(code, rt, out=say)
    if state is not None:
        state.update(program=program, recorder=recorder)
    try:
        program.run(timeout_s)
    finally:
        bar.close()
    if program.failures:
        print(f"hal-hil: {'; '.join(program.failures)}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
