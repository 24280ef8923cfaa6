"""Load and soak in virtual time (issue 10, scope 4): the host and six drives at 1 kHz SYNC in
CSP on the in-process bus at 1 Mbit/s, with foreign traffic beyond what the bus can carry.

    python bench/soak.py [--minutes 10] [--move-ms 3000] [--out DIR]

* The host: hal_hil's ``Master`` + ``MotionRuntime`` (as sim_bridge/fault_campaign.py), from
  configs/robot.yaml with SYNC every 1 ms and the PDO layout that fits 1 Mbit/s (as
  bench/bench_rack.py's "fitted" case, about 88 % of the bus), set from robot.yaml alone: each
  joint's drive profile maps ``pdo: {rpdo2: ['0x607A']}`` (4-byte target, no feed-forward
  object, hence no dynamics model: the host would compute torques it cannot send) and
  ``startup_sdo: [{index: 0x1800, sub: 2, value: 2}]`` (TPDO1 every 2nd SYNC: the host maps
  TPDO1 with transmission type 1, a start-up write after the mapping changes it; CiA 301 lets
  sub-index 2 change while the PDO is valid). TPDO1 stays 0x6041 + 0x6064 + 0x6061 (7 bytes).
* The rack: configs/stanford_arm.yaml, six drives and the MuJoCo arm (sim_bridge.EmbeddedArm,
  its candump log written by ``hal_hil.candump.CandumpWriter``).
* Motion: all six joints back and forth, ``--move-ms`` per move, one after another (enable,
  move, terminate: brakes close; then the next), for ``--minutes`` of simulated time.
* Foreign traffic: a further bus connection sends 8-byte frames on 0x7E0 (the lowest priority
  here) as fast as its transmit queue (64 frames) accepts: every ``--foreign-us`` it tops its
  queue up until a send is refused. Offered load > 1: the wire arbitrates.

Reported (JSON on stdout; progress on stderr when it is a terminal), for the soak window:
frames lost per thousand (the drives' TPDOs owed per SYNC against those the host received; the
RPDOs the host sent against those delivered), late per thousand (a TPDO for SYNC k delivered
after SYNC k + 1; an RPDO2 sent after SYNC k, latched at k + 1, delivered after SYNC k + 1),
SYNC period jitter p99 and max from the frames' timestamps on the wire, CPU seconds per
simulated second (``time.process_time``; the host's share from timing its frame deliveries and
timers with ``perf_counter``), RSS every simulated minute (first, last, max, growth; with
``--tracemalloc`` the top allocation growth), bus load, the foreign sender's accepted and
refused sends, and every frame of the candump log counted by kind against the wire's count.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import re
import shutil
import sys
import tempfile
import time
from collections import Counter, deque
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import can  # noqa: E402
import numpy as np  # noqa: E402

from hal_hil import cia402  # noqa: E402
from hal_hil.clock import HostTimeoutError  # noqa: E402
from hal_hil.embedded import CONFIGS, EmbeddedRobot  # noqa: E402
from hal_hil.master import MasterError  # noqa: E402
from hal_hil.motion import STARTED, TERMINATED, MotionRuntime, MoveError  # noqa: E402
from hal_hil.trajectory import GoTable, Via  # noqa: E402
from sim_bridge.inproc_bus import InProcessBus  # noqa: E402
from sim_bridge.soak import (  # noqa: E402
    FOREIGN_ID,
    count_kinds,
    per_thousand,
    proc_sample,
    read_candump,
    rss_summary,
)

SYNC_US = 1000
OFFSETS = (0.2, 0.1, 0.05, 0.3, -0.2, 0.4)  # per joint, rad (m for the boom)
NODES = range(1, 7)
PROFILE = ("sim: &sim {brake_open_bit: 14, pdo: {rpdo2: ['0x607A']}, "
           "startup_sdo: [{index: 0x1800, sub: 2, value: 2}]}")


def robot_yaml(folder: Path) -> Path:
    """configs/robot.yaml at 1 ms SYNC with the fitted layout (module docstring)."""
    text = (CONFIGS / "robot.yaml").read_text()
    text, n1 = re.subn(r"sync_period_us: \d+", f"sync_period_us: {SYNC_US}", text)
    text, n2 = re.subn(r"sim: &sim \{brake_open_bit: 14\}", PROFILE, text)
    text, n3 = re.subn(r"^model: .*$", "", text, flags=re.M)
    assert n1 == n2 == n3 == 1, "configs/robot.yaml changed: update bench/soak.py"
    p = folder / "robot.yaml"
    p.write_text(text)
    shutil.copy(CONFIGS / "servo_drive.eds", folder / "servo_drive.eds")
    return p


class Timed:
    """Wall time inside the wrapped callables (one thread: the split of process time)."""

    def __init__(self) -> None:
        self.s = 0.0

    def wrap(self, fn):
        pc = time.perf_counter

        def timed(*a, **kw):
            t = pc()
            try:
                return fn(*a, **kw)
            finally:
                self.s += pc() - t
        return timed


def hist_percentile(h: Counter, q: float) -> int | None:
    n = sum(h.values())
    if not n:
        return None
    rank = max(1, -(-q * n // 100))
    seen = 0
    for v in sorted(h):
        seen += h[v]
        if seen >= rank:
            return v
    return max(h)


def run(args: argparse.Namespace) -> dict:
    out_dir = Path(args.out) if args.out else \
        ROOT / "runs" / f"soak-{time.strftime('%Y%m%d-%H%M%S')}"
    out_dir.mkdir(parents=True, exist_ok=True)
    log_path = out_dir / "candump.log"
    tmp = Path(tempfile.mkdtemp(prefix="soak-"))
    cpu_start, wall_start = time.process_time(), time.perf_counter()
    if args.tracemalloc:
        import tracemalloc
        tracemalloc.start(1)  # one frame: a full traceback slows the soak 20-fold
    robot = EmbeddedRobot(robot_yaml(tmp), candump=log_path)
    arm, wire, master = robot.arm, robot.arm.wire, robot.master
    host_t, bench_t = Timed(), Timed()
    # the host's CPU: its frame deliveries and its timers (SYNC, heartbeat, watch)
    host_bus = arm.host_bus
    host_bus._deliver = host_t.wrap(host_bus._deliver)
    clock = robot.clock
    real_call_every = clock.call_every
    clock.call_every = lambda period, fn, spin_s=None: real_call_every(  # type: ignore[method-assign]
        period, host_t.wrap(fn), spin_s)

    # ---- the bench's own counting (its time is measured and reported apart) ----------------
    # Each TPDO and RPDO is tagged when it is queued, (SYNC number, in the window), and the tag
    # is taken back when the frame is delivered: frames of one identifier leave in order.
    st = {"syncs": 0, "counting": False, "tag": (0, False)}
    tags: dict[int, deque] = {base + n: deque() for n in NODES for base in (0x180, 0x200, 0x300)}
    c: Counter = Counter()
    sync_hist: Counter = Counter()  # interval between SYNCs on the wire, ns
    last_sync = [None]

    def monitor(msg: can.Message) -> None:
        cid = msg.arbitration_id
        if cid == 0x080:
            st["syncs"] += 1
            t = round(msg.timestamp * 1e9)
            if st["counting"] and last_sync[0] is not None:
                sync_hist[t - last_sync[0]] += 1
            last_sync[0] = t
            return
        q = tags.get(cid)
        if q is not None:
            st["tag"] = k, counted = q.popleft()
            if counted:
                kind = ("tpdo", "rpdo1", "rpdo2")[(cid >> 8) - 1]
                c[f"{kind}_delivered"] += 1
                # TPDO: sent at SYNC k, late after SYNC k + 1; RPDO2: sent after SYNC k,
                # latched at SYNC k + 1, late if SYNC k + 1 went first
                if kind != "rpdo1" and st["syncs"] > k:
                    c[f"{kind}_late"] += 1
        elif cid == FOREIGN_ID and st["counting"]:
            c["foreign_delivered"] += 1

    wire.monitors.append(bench_t.wrap(monitor))

    def tagging(send, sync_number, at: int):
        def tagged(*a):
            msg = a[at]
            q = tags.get(msg.arbitration_id)
            if q is None:
                return send(*a)
            tag = (sync_number(), st["counting"])
            q.append(tag)  # before: the send may deliver it at once
            try:
                send(*a)
            except can.CanError:
                q.pop()
                if tag[1]:
                    c["refused_" + ("tpdo", "rpdo1", "rpdo2")[(msg.arbitration_id >> 8) - 1]] += 1
                raise
            if tag[1]:
                c[("tpdo", "rpdo1", "rpdo2")[(msg.arbitration_id >> 8) - 1] + "_sent"] += 1
        return tagged

    rack_bus = arm.rack_bus
    # the drives' TPDOs: the SYNC they answer is the one being delivered
    rack_bus.send_from = tagging(rack_bus.send_from, lambda: st["syncs"], 1)
    # the host's RPDOs: the SYNC it has sent last (its k; the wire's k-th SYNC)
    host_send = tagging(host_bus.send, lambda: master.sync_count, 0)
    host_bus.send = host_send

    def host_heard(msg: can.Message) -> None:
        if 0x181 <= msg.arbitration_id <= 0x186 and st["tag"][1]:
            c["tpdo_host_received"] += 1

    host_bus.add_listener(host_heard)

    # ---- boot and settle ----------------------------------------------------------------------
    rt = MotionRuntime.running(master)
    boot_s = wire.now
    for lk in master.joints.values():  # the layout robot.yaml asked for
        assert [e.index for e in lk.layout.rpdos["rpdo2"].entries] == [0x607A], lk.cfg.name
        assert lk.layout.feed_forward == "off", lk.cfg.name

    # ---- foreign traffic ----------------------------------------------------------------------
    # a background connection: a send from the host's own code (enable's controlwords, SDO)
    # returns once only its frames wait, though it keeps its queue full for good
    foreign = InProcessBus(arm.channel_name, bitrate=wire.bitrate, background=True)
    # it hears every frame too: without a listener they would queue in it for good (a
    # python-can bus nobody reads; the soak's first cause of memory growth)
    foreign.add_listener(lambda m: None)
    payloads = [bytes([i, 0x55, 0xAA, 0x0F, 0xF0, 0x33, 0xCC, i ^ 0xFF]) for i in range(64)]
    fi = [0]

    def top_up() -> None:
        while True:
            try:
                foreign.send(can.Message(arbitration_id=FOREIGN_ID, is_extended_id=False,
                                         data=payloads[fi[0] & 63]))
            except can.CanError:
                c["foreign_refused"] += 1
                return
            fi[0] += 1
            c["foreign_accepted"] += 1

    # ---- the window -----------------------------------------------------------------------------
    rss: list[int] = []
    rss_t: list[float] = []
    snaps = []
    sim_s = args.minutes * 60.0

    def sample_rss() -> None:
        s = proc_sample("self")
        if s is not None:
            rss.append(s[1])
            rss_t.append(round(wire.now - t0, 1))
        if args.tracemalloc:
            import tracemalloc
            snaps.append(tracemalloc.take_snapshot())

    bar = None
    if sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=round(sim_s), unit="sim s", file=sys.stderr, smoothing=0.05)
    cancel_foreign = wire.call_every(args.foreign_us * 1000, bench_t.wrap(top_up))
    t0 = wire.now
    st["counting"] = True
    k0 = st["syncs"]
    wire.reset_load()
    cpu0, wall0 = time.process_time(), time.perf_counter()
    host0, bench0 = host_t.s, bench_t.s
    sample_rss()
    cancels = [cancel_foreign, wire.call_every(60 * 10**9, bench_t.wrap(sample_rss))]
    if bar is not None:
        cancels.append(wire.call_every(10**9, lambda: bar.update(1)))
    moves = {"moves": 0, "completed": 0, "failures": []}
    home = np.array(rt.positions())
    goals = [home + np.array(OFFSETS), home]
    consecutive = 0
    while wire.now - t0 < sim_s and consecutive < 3:
        goal = goals[moves["moves"] % 2]
        moves["moves"] += 1
        device = None
        try:
            go = GoTable(tuple(rt.positions()),
                         (Via(tuple(float(x) for x in goal), args.move_ms, 1),))
            device = rt.start_move(rt.prepare_move(go), 0b111111)
            rt.wait(device, args.move_ms * 1e-3 + 5)
            ok = device.status() == {n: STARTED | TERMINATED for n in rt.names}
            rt.terminate(device)
            if not ok:
                raise MoveError(f"ended {device.status()}: {device.stopped_by}")
            moves["completed"] += 1
            consecutive = 0
        except (MoveError, HostTimeoutError, MasterError, can.CanError) as exc:
            consecutive += 1
            f = {"move": moves["moves"], "t_s": round(wire.now - t0, 3), "why": str(exc)[:300]}
            moves["failures"].append(f)
            try:
                f["unconfirmed_after_stop"] = rt.shutdown()
            except Exception as exc2:  # reported; the soak goes on
                f["stop_error"] = str(exc2)[:200]
            if device is not None and device in rt.devices:
                rt.devices.remove(device)
            for link in master.joints.values():
                if link.state is cia402.State.FAULT:
                    master.controlword(link.cfg.node_id, cia402.FAULT_RESET)
            robot.clock.sleep(0.2)
    # the window ends on a SYNC boundary with an even count (TPDO1 every 2nd SYNC)
    while (st["syncs"] - k0) % 2:
        wire.run_for(SYNC_US * 1e-6 / 4)
    st["counting"] = False
    k1 = st["syncs"]
    sample_rss()
    t1 = wire.now
    cpu1, wall1 = time.process_time(), time.perf_counter()
    host1, bench1 = host_t.s, bench_t.s
    load, offered = wire.bus_load(), wire.offered_load()
    for cancel in cancels:
        cancel()
    if bar is not None:
        bar.close()
    wire.run_for(0.01)  # what the foreign queue still held
    unconfirmed = rt.shutdown()
    emcy = {n: [f"0x{x:04X}" for x in lk.emcy_log] for n, lk in master.joints.items()
            if lk.emcy_log}
    foreign.shutdown()
    delivered_total = wire.frames_delivered
    errored = wire.frames_errored
    refused_total = wire.frames_refused
    robot.close()  # closes the candump log
    def top(a, b) -> list[dict]:
        rows = []
        for d in b.compare_to(a, "lineno")[:8]:
            frame = d.traceback[0]
            rows.append({"where": f"{frame.filename}:{frame.lineno}",
                         "size_diff_kib": round(d.size_diff / 1024, 1),
                         "count_diff": d.count_diff})
        return rows

    growth = {}
    if args.tracemalloc and len(snaps) >= 2:
        growth["first_minute"] = top(snaps[0], snaps[1])
        if len(snaps) >= 3:
            growth["after_first_minute"] = top(snaps[1], snaps[-1])
    # ---- the candump log, every frame accounted for ---------------------------------------------
    ids = (i for _, i, _ in read_candump(log_path))
    kinds = count_kinds(ids)
    lines = sum(kinds.values())
    shutil.rmtree(tmp, ignore_errors=True)

    window_sim = t1 - t0
    n_sync = k1 - k0
    owed = 3 * n_sync  # six drives, TPDO1 every 2nd SYNC
    cpu, wall = cpu1 - cpu0, wall1 - wall0
    host_share = (host1 - host0) / wall if wall else 0.0
    bench_share = (bench1 - bench0) / wall if wall else 0.0
    jit: Counter = Counter()
    for d, n in sync_hist.items():
        jit[abs(d - SYNC_US * 1000)] += n
    res = {
        "benchmark": "soak in virtual time: host Master + MotionRuntime, 6 drives, CSP, "
                     "1 ms SYNC, 1 Mbit/s in-process bus, foreign traffic",
        "pdo_layout": "RPDO2 = 0x607A (4 B, latched); TPDO1 = 0x6041 + 0x6064 + 0x6061 (7 B) "
                      "every 2nd SYNC (transmission type 2 by startup_sdo); RPDO1 0x6040 + "
                      "0x6060 on events",
        "simulated_s": round(window_sim, 3), "boot_s": round(boot_s, 3),
        "wall_s": round(wall, 1), "real_time_factor": round(window_sim / wall, 3) if wall else None,
        "moves": {**moves, "move_ms": args.move_ms, "emcy": emcy,
                  "unconfirmed_at_end": unconfirmed},
        "bus": {"load": round(load, 4), "offered_load": round(offered, 4),
                "frames_errored": errored},
        "foreign": {"id": f"0x{FOREIGN_ID:03X}", "try_every_us": args.foreign_us,
                    "accepted": c["foreign_accepted"], "refused": c["foreign_refused"],
                    "delivered": c["foreign_delivered"],
                    "delivered_per_s": round(c["foreign_delivered"] / window_sim, 1)},
        "sync": {"count": n_sync, "jitter_p99_us": hist_percentile(jit, 99) / 1000,
                 "jitter_max_us": max(jit) / 1000,
                 "interval_min_us": min(sync_hist) / 1000,
                 "interval_max_us": max(sync_hist) / 1000},
        "tpdo": {"owed": owed, "sent_by_drives": c["tpdo_sent"],
                 "refused_drive_queue_full": c["refused_tpdo"],
                 "delivered_on_wire": c["tpdo_delivered"],
                 "received_by_host": c["tpdo_host_received"],
                 "lost_per_thousand": per_thousand(owed - c["tpdo_host_received"], owed),
                 "late": c["tpdo_late"],
                 "late_per_thousand": per_thousand(c["tpdo_late"], c["tpdo_delivered"])},
        "rpdo": {"rpdo2_sent": c["rpdo2_sent"], "rpdo2_delivered": c["rpdo2_delivered"],
                 "rpdo1_sent": c["rpdo1_sent"], "rpdo1_delivered": c["rpdo1_delivered"],
                 "host_sends_refused": c["refused_rpdo1"] + c["refused_rpdo2"],
                 "lost_per_thousand": per_thousand(
                     c["rpdo2_sent"] + c["rpdo1_sent"] - c["rpdo2_delivered"]
                     - c["rpdo1_delivered"], c["rpdo2_sent"] + c["rpdo1_sent"]),
                 "rpdo2_late": c["rpdo2_late"],
                 "rpdo2_late_per_thousand": per_thousand(c["rpdo2_late"],
                                                         c["rpdo2_delivered"])},
        "cpu": {"process_s_per_sim_s": round(cpu / window_sim, 4),
                "host_s_per_sim_s": round(cpu * host_share / window_sim, 4),
                "bench_counting_s_per_sim_s": round(cpu * bench_share / window_sim, 4),
                "rack_bus_and_rest_s_per_sim_s": round(
                    cpu * (1 - host_share - bench_share) / window_sim, 4),
                "host_share": round(host_share, 3)},
        "rss": {**rss_summary(rss), "every_sim_s": 60, "at_sim_s": rss_t,
                "samples_mib": [round(x / 1024, 2) for x in rss]},
        "frames": {"candump_log": str(log_path), "candump_lines": lines, "by_kind": kinds,
                   "wire_delivered": delivered_total,
                   "lines_equal_wire_delivered": lines == delivered_total,
                   "wire_refused_tx_full": refused_total},
        "whole_run_cpu_s": round(time.process_time() - cpu_start, 1),
        "whole_run_wall_s": round(time.perf_counter() - wall_start, 1),
    }
    if args.tracemalloc:
        res["tracemalloc_top_growth"] = growth
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="simulated minutes")
    ap.add_argument("--move-ms", type=int, default=3000, help="each move's duration")
    ap.add_argument("--foreign-us", type=int, default=100,
                    help="the foreign sender tops its queue up this often")
    ap.add_argument("--tracemalloc", action="store_true",
                    help="trace allocations (slow): top growth after the first minute")
    ap.add_argument("--out", default=None, help="folder for candump.log and soak.json")
    args = ap.parse_args(argv)
    res = run(args)
    text = json.dumps(res, indent=2)
    out = Path(res["frames"]["candump_log"]).parent
    (out / "soak.json").write_text(text + "\n")
    print(text)
    with contextlib.suppress(Exception):
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
