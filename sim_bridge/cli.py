"""``hal-sim``: the rack of simulated CiA 402 drives and the MuJoCo arm, on a CAN bus, in real
time, until stopped.

    hal-sim --interface socketcan --channel vcan0            # separate processes on vcan0
    hal-sim --config configs/stanford_arm.yaml --interface inproc --channel arm
    hal-sim --config configs/stanford_arm_plain.yaml ...      # six plain CiA 402 drives

It powers the drives on (each sends its boot-up message), then serves the bus: the rack steps
its plant on each SYNC it receives and free-runs at the servo rate while there is none. It logs
every node's state changes (NMT, CiA 402 state, brake, error code). Ctrl-C (or SIGTERM) makes
every drive disable voltage, holding while its brake closes, and then leaves cleanly. A bad
argument or configuration is refused with a one-line reason and exit status 2. It writes a
run folder (``runs/hal-sim-<timestamp>/`` or ``--out DIR``: every frame it received and sent as
``candump -L``, a summary of what it served and how each drive ended; docs/run-folder.md).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from pathlib import Path

import can

from hal_hil.candump import CandumpWriter
from hal_hil.cli_args import ArgumentParser
from hal_hil.run import job as run_job
from hal_hil.socket_buffer import deepen_receive_buffer
from sim_bridge.config import ConfigError, load_rack_config
from sim_bridge.inproc_bus import InProcessBus
from sim_bridge.rack import Rack

DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "configs" / "stanford_arm.yaml"
log = logging.getLogger("hal-sim")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = ArgumentParser(prog="hal-sim", description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="rack YAML")
    ap.add_argument("--interface", default="socketcan", help="python-can interface")
    ap.add_argument("--channel", default="vcan0", help="python-can channel")
    ap.add_argument("--bitrate", type=int, default=None, help="override the config's bitrate")
    ap.add_argument("--duration", type=float, default=None,
                    help="stop by itself after this many seconds (as on Ctrl-C)")
    ap.add_argument("--out", type=Path, default=None,
                    help="run folder (default runs/hal-sim-<timestamp>): candump log, summary")
    ap.add_argument("--no-plots", action="store_true", help="leave bus_load.png out")
    ap.add_argument("--log-level", default="INFO",
                    choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    return ap.parse_args(argv)


# owed servo ticks run in twos between looks at the socket: a look is a system call (80 us
# under User-Mode Linux, where a tick of six drives is some 350 us), a frame waits at most two
TICKS_BETWEEN_RECEIVES = 2
# with no SYNC the rack free-runs: it wakes every 10 ms and runs the ticks due (heartbeats and
# timers 10 ms coarse, frames still served at once), not every servo period: each wake is
# system calls, and under User-Mode Linux a wake a millisecond cost an idle hal-sim 35 % CPU
FREE_RUN_WAKE_US = 10_000
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s hal-sim %(message)s")
    logging.getLogger("canopen").setLevel(logging.WARNING)  # its SDO server chats at INFO
    logging.getLogger("can").setLevel(logging.WARNING)
    try:
        cfg = load_rack_config(args.config)
    except ConfigError as exc:
        print(f"hal-sim: {exc}", file=sys.stderr)
        return 2
    bitrate = args.bitrate or cfg.bitrate
    try:
        bus = can.Bus(interface=args.interface, channel=args.channel, bitrate=bitrate)
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
        print(f"hal-sim: cannot open {args.interface} channel {args.channel}: {exc}",
              file=sys.stderr)
        return 2
    wire = bus.wire if isinstance(bus, InProcessBus) else None
    deepen_receive_buffer(bus)
    t0 = time.monotonic()

    def wall_us() -> int:
        return round((time.monotonic() - t0) * 1e6)

    clock = (lambda: wire.now_ns // 1000) if wire is not None else wall_us
    try:
        rack = Rack(cfg, bus, clock)
    except ValueError as exc:
        print(f"hal-sim: {args.config}: {exc}", file=sys.stderr)
        bus.shutdown()
        return 2
    folder = run_job.start(args.out, "hal-sim")
    capture = CandumpWriter(folder / run_job.LOG_NAME, args.channel)
    if wire is not None:
        wire.monitors.append(capture)  # every frame on the in-process bus, virtual time
    else:
        rack.taps.append(capture)
    names = {jc.node_id: jc.name for jc in cfg.joints}
    rack.on_state_change = lambda node, what: log.info("node %d (%s): %s", node.id,
                                                       names[node.id], what)
    stop = []

    def on_signal(signum: int, frame: object) -> None:
        stop.append(signum)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    log.info("%d drives on %s %s at %d bit/s, servo %d us; Ctrl-C stops",
             len(rack.nodes), args.interface, args.channel, bitrate, cfg.servo_period_us)
    for node in rack.nodes:
        log.info("node %d (%s): %s profile, %s", node.id, names[node.id], node.profile.name,
                 node.profile.eds.name)
    period_s = cfg.servo_period_us * 1e-6
    if wire is not None:
        bus.add_listener(rack.on_message)
        rack.attach_virtual(wire)
    else:
        rack.defer_ticks = True
    rack.power_on()
    try:
        while not stop:
            if args.duration is not None and time.monotonic() - t0 >= args.duration:
                break
            if wire is not None:  # the in-process bus, paced to the wall clock
                wire.run_until(round((time.monotonic() - t0) * 1e9))
                time.sleep(period_s)
                continue
            # frames first: a SYNC's servo ticks run while nothing waits (Rack.defer_ticks)
            wake_us = rack.next_poll_us(FREE_RUN_WAKE_US)
            timeout = 0.0 if rack.owed_ticks else (wake_us - wall_us()) * 1e-6
            msg = bus.recv(timeout=max(0.0, timeout))
            if msg is None and not rack.owed_ticks and rack.sync_locked() and \
                    wall_us() - wake_us > rack.expected_sync_period_us():
                # woken a period late: this process was starved, not the master silent. A
                # SYNC may be due on the bus this instant: look once more before declaring
                # it lost (a real drive's timer would not have overslept)
                msg = bus.recv(timeout=rack.expected_sync_period_us() * 1e-6)
            if msg is not None:
                rack.on_message(msg)
            elif rack.owed_ticks:
                rack.run_owed_ticks(TICKS_BETWEEN_RECEIVES)
            else:
                rack.poll()
    except can.CanError as exc:
        log.error("bus error: %s", exc)
    finally:
        log.info("stopping: closing brakes")
        rack.close_brakes()
        log.info("brakes applied on %d drives; %d SYNCs and %d frames served; simulated "
                 "%.2f s in %.2f s; %d ticks dropped to keep up",
                 sum(n.drive.brake.is_closed for n in rack.nodes), rack.syncs, rack.frames_in,
                 rack.time_us * 1e-6 - rack.started_us * 1e-6, time.monotonic() - t0,
                 rack.dropped_ticks)
        bus.shutdown()
        capture.close()
        _summarise(folder, args, cfg, rack, names, time.monotonic() - t0, wire is not None)
    return 0


def _summarise(folder: Path, args: argparse.Namespace, cfg, rack: Rack, names: dict,
               wall_s: float, virtual: bool) -> None:
    """The run folder's summary: what the rack served and how each drive ended."""
    nodes = {}
    for n in rack.nodes:
        d = n.drive
        nodes[names[n.id]] = {"node": n.id, "nmt": n.nmt.state.name, "state": d.sm.state.name,
                              "brake": "applied" if d.brake.is_closed else "open",
                              "error_code": f"0x{d.error_code:04X}"}
    facts = {"config": str(args.config), "interface": args.interface, "channel": args.channel,
             "syncs": rack.syncs, "frames_in": rack.frames_in,
             "dropped_ticks": rack.dropped_ticks, "send_errors": rack.send_errors,
             "drives": nodes}
    simulated = (rack.time_us - rack.started_us) * 1e-6
    run_job.finish(folder, "hal-sim", exit_status=0, bitrate=args.bitrate or cfg.bitrate,
                   facts=facts, wall_s=wall_s, simulated_s=simulated if virtual else None,
                   plots=not args.no_plots)
    log.info("run folder: %s", folder)


if __name__ == "__main__":
    sys.exit(main())
