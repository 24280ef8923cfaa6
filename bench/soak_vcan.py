"""Soak on vcan0 (issue 10, scope 4): hal-sim's six drives and the host as separate processes,
background frames from can-utils' ``cangen``, the bus captured by ``candump``.

    tools/vcan-vm .venv/bin/python bench/soak_vcan.py [--seconds 120] [--sync-ms 10] [--gap-ms 10]

Processes (all on vcan0; in User-Mode Linux they share the guest's one CPU, docs/vcan.md):

* ``candump -L -r 8388608 vcan0`` > ``wire.log``: the bus;
* ``hal-sim`` (``python -m sim_bridge.cli``, configs/stanford_arm.yaml): six drives and the
  MuJoCo arm; its run folder's log holds every frame it received and sent, in its order;
* the host: this script with ``--role host`` (hal_hil's ``Master`` + ``MotionRuntime``, wall
  clock, SYNC from the kernel's broadcast manager), robot.yaml on vcan0 at ``--sync-ms`` with the
  vcan tier's heartbeat margins and no dynamics model (tests/vcan/guest.py), moving all six
  joints back and forth (``--move-ms`` each: enable, move, terminate, the next) for
  ``--seconds``; it logs every frame it sends and receives (``host.log``);
* ``cangen vcan0 -g GAP -I 7E0 -L 8``: background frames, 1000 / GAP per second, from the moment
  the host is booted to the end of the soak.

From the three logs (the frames are matched by identifier and kernel timestamp, which every
socket on vcan0 gets alike), for the soak window (first move to last termination):

* TPDOs: each of the window's SYNCs on the wire owes one TPDO1 per drive; the SYNC a TPDO answers
  is the last SYNC before it in hal-sim's own log; *lost* = owed but not received by the host
  (split: never sent by hal-sim, or sent and not received), *late* = on the wire after the next
  SYNC;
* RPDOs: sent by the host (its log) against received by hal-sim; an RPDO2 (target, latched at
  the next SYNC) is *late* if it is on the wire after the SYNC following the one it answered;
* SYNC jitter: |interval - period| between consecutive SYNCs on the wire, p99 and max;
* CPU and RSS of each process from /proc every ``--sample-s`` (CPU s per wall s over the window,
  RSS first / last / max / growth), and the guest's CPU busy share from /proc/stat;
* frame accounting: candump's lines by kind (sim_bridge/soak.py) against vcan0's own
  tx_packets count over the capture.

Prints one JSON object; the logs stay in ``--out`` (default runs/soak-vcan-<timestamp>).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from sim_bridge.soak import (  # noqa: E402
    FOREIGN_ID,
    count_kinds,
    machine_cpu,
    nearest,
    per_thousand,
    percentile,
    proc_sample,
    read_candump,
    rss_summary,
    sync_jitter,
)
from tests.vcan.guest import vcan0_up  # noqa: E402 (the vcan tier's one check)

# the vcan tier's margins (tests/vcan/guest.py): a guest starved for a second is not a lost drive
NODE_TIMEOUT_MS = 3000
DRIVE_TIMEOUT_MS = 4000
CANDUMP = ["candump", "-L", "-r", str(8 << 20), "vcan0"]
OFFSETS = (0.2, 0.1, 0.05, 0.3, -0.2, 0.4)  # per joint, rad (m for the boom)
NODES = range(1, 7)


def robot_yaml(folder: Path, sync_us: int) -> Path:
    text = (ROOT / "configs" / "robot.yaml").read_text()
    for old, new in (("sync_period_us: 10000", f"sync_period_us: {sync_us}"),
                     ("interface: inproc", "interface: socketcan"),
                     ("channel: arm", "channel: vcan0"),
                     ("node_timeout_ms: 350", f"node_timeout_ms: {NODE_TIMEOUT_MS}"),
                     ("drive_timeout_ms: 500", f"drive_timeout_ms: {DRIVE_TIMEOUT_MS}"),
                     ("model: stanford_arm.xml", "")):
        assert old in text, old
        text = text.replace(old, new)
    p = folder / "robot.yaml"
    p.write_text(text)
    (folder / "servo_drive.eds").write_text((ROOT / "configs" / "servo_drive.eds").read_text())
    return p


def vcan_packets() -> int:
    return int(Path("/sys/class/net/vcan0/statistics/tx_packets").read_text())


# ---- the host process ------------------------------------------------------------------------

def host_main(args: argparse.Namespace) -> int:
    import can
    import numpy as np

    from hal_hil import cia402
    from hal_hil.clock import HostTimeoutError, WallClock
    from hal_hil.config import load_robot_config
    from hal_hil.master import Master, MasterError
    from hal_hil.motion import STARTED, TERMINATED, MotionRuntime, MoveError
    from hal_hil.trajectory import GoTable, Via

    cfg = load_robot_config(args.config)
    tx_ids = {0x000, 0x700 + cfg.master_node_id} | {
        base + n for n in NODES for base in (0x200, 0x300, 0x400, 0x500, 0x600)}
    bus = can.Bus(interface="socketcan", channel="vcan0")
    if args.host_rcvbuf:  # a diagnostic: the host's socket as deep as hal-sim's
        for option in (getattr(socket, "SO_RCVBUFFORCE", 33), socket.SO_RCVBUF):
            try:
                bus.socket.setsockopt(socket.SOL_SOCKET, option, args.host_rcvbuf)
                break
            except OSError:
                continue
    master = Master(cfg, bus, WallClock())
    log = Path(args.host_log).open("w", buffering=1 << 16)  # noqa: SIM115
    lock = threading.Lock()  # the notifier's thread and the main thread both send
    seen_foreign = [False]

    def tap(msg: can.Message) -> None:  # every frame the master sends and receives
        if msg.is_error_frame:
            return
        cid = msg.arbitration_id
        if cid in tx_ids:  # the host's own: stamped when its send returned
            line = f"T {round(time.time() * 1e6)} {master.sync_count} {cid:X}\n"
        else:  # received: the kernel's timestamp, as candump's; the SYNC count before it
            line = f"R {round(msg.timestamp * 1e6)} {master.sync_count} {cid:X}\n"
            if cid == FOREIGN_ID:
                seen_foreign[0] = True
        with lock:
            log.write(line)

    master.taps.append(tap)
    out: dict = {"moves": 0, "completed": 0, "failures": [],
                 "host_rcvbuf_bytes": bus.socket.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)}
    try:
        master.boot(timeout_s=90)
        master.start_sync()
        time.sleep(0.5)
        rt = MotionRuntime(master)  # no dynamics model (the vcan tier's guest)
        rt.enable_timeout_s = 10.0
        Path(args.ready).write_text(str(time.time()))
        deadline = time.monotonic() + 60
        while not seen_foreign[0] and time.monotonic() < deadline:
            time.sleep(0.1)  # cangen has started: the window is under load from its start
        out["foreign_seen_before_window"] = seen_foreign[0]
        home = np.array(rt.positions())
        goals = [home + np.array(OFFSETS), home]
        out["t0_us"] = round(time.time() * 1e6)
        out["sync_count_t0"] = master.sync_count
        t_end = time.monotonic() + args.seconds
        i = 0
        while time.monotonic() < t_end:  # failures are findings: the soak goes on
            goal = goals[i % 2]
            i += 1
            out["moves"] += 1
            device = None
            try:
                q = rt.positions()
                go = GoTable(tuple(q), (Via(tuple(float(x) for x in goal), args.move_ms, 1),))
                device = rt.start_move(rt.prepare_move(go), 0b111111)
                rt.wait(device, args.move_ms * 1e-3 + 20)
                ok = device.status() == {n: STARTED | TERMINATED for n in rt.names}
                rt.terminate(device, timeout_s=10.0)
                if not ok:
                    raise MoveError(f"ended {device.status()}: {device.stopped_by}")
                out["completed"] += 1
            except (MoveError, HostTimeoutError, MasterError, can.CanError) as exc:
                failure = {"move": out["moves"],
                           "t_s": round(time.time() - out["t0_us"] * 1e-6, 2),
                           "why": str(exc)[:400]}
                out["failures"].append(failure)
                try:
                    failure["unconfirmed_after_stop"] = rt.shutdown()
                except Exception as exc2:  # reported; the soak goes on
                    failure["stop_error"] = str(exc2)[:200]
                if device is not None and device in rt.devices:
                    rt.devices.remove(device)
                for link in master.joints.values():  # a faulted drive: reset, then retry
                    if link.state is cia402.State.FAULT:
                        master.controlword(link.cfg.node_id, cia402.FAULT_RESET)
                time.sleep(0.5)
        out["t1_us"] = round(time.time() * 1e6)
        out["sync_count_t1"] = master.sync_count
        out["emcy"] = {n: [f"0x{c:04X}" for c in lk.emcy_log] for n, lk in master.joints.items()
                       if lk.emcy_log}
        out["lost"] = [lk.cfg.name for lk in master.joints.values() if lk.lost]
        out["foreign_on_own_ids"] = master.foreign.counts
    finally:
        try:
            out["unconfirmed_at_close"] = master.stop_drives()
            master.close()
        finally:
            bus.shutdown()
            log.close()
            ru = resource.getrusage(resource.RUSAGE_SELF)
            out["rusage_cpu_s"] = round(ru.ru_utime + ru.ru_stime, 2)
            print(json.dumps(out), flush=True)
    return 0


# ---- the orchestrator ------------------------------------------------------------------------

def _stop(p: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 60.0) -> float | None:
    """Signal, reap, and return the child's CPU seconds (wait4's rusage)."""
    if p.returncode is not None:
        return None
    with contextlib.suppress(ProcessLookupError):
        p.send_signal(sig)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pid, status, ru = os.wait4(p.pid, os.WNOHANG)
        if pid:
            p.returncode = os.waitstatus_to_exitcode(status)
            return ru.ru_utime + ru.ru_stime
        time.sleep(0.1)
    p.kill()
    _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    return ru.ru_utime + ru.ru_stime


def orchestrate(args: argparse.Namespace) -> int:
    if not vcan0_up():
        print("soak_vcan: no vcan0 here: run it with tools/vcan-vm .venv/bin/python "
              "bench/soak_vcan.py", file=sys.stderr)
        return 2
    sync_us = round(args.sync_ms * 1000)
    out = Path(args.out) if args.out else \
        ROOT / "runs" / f"soak-vcan-{int(args.sync_ms)}ms-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    cfg = robot_yaml(out, sync_us)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    t_start = time.monotonic()
    with (out / "wire.log").open("w") as f:
        candump = subprocess.Popen(CANDUMP, stdout=f)
    time.sleep(1.0)
    pk0 = vcan_packets()
    sim_err = (out / "hal-sim.err").open("w")
    sim = subprocess.Popen([sys.executable, "-m", "sim_bridge.cli", "--interface", "socketcan",
                            "--channel", "vcan0", "--out", str(out / "sim"), "--no-plots"],
                           cwd=ROOT, stderr=sim_err, env=env)
    ready = out / "ready"
    host_out = (out / "host.json").open("w")
    host_err = (out / "host.err").open("w")
    host = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--role", "host",
                             "--config", str(cfg), "--seconds", str(args.seconds),
                             "--move-ms", str(args.move_ms), "--host-log", str(out / "host.log"),
                             "--host-rcvbuf", str(args.host_rcvbuf),
                             "--ready", str(ready)], cwd=ROOT, stdout=host_out, stderr=host_err,
                            env=env)
    procs = {"host": host, "hal_sim": sim, "candump": candump}
    cangen = None
    samples: dict[str, list[tuple[float, float, int]]] = defaultdict(list)  # (t, cpu, rss)
    machine: list[tuple[float, float, float]] = []
    host_cpu = None
    while True:
        now = time.time()
        for name, p in procs.items():
            if p.returncode is None:
                s = proc_sample(p.pid)
                if s is not None and s[1]:  # (an exiting process has no RSS)
                    samples[name].append((now, *s))
        s = proc_sample("self")
        samples["orchestrator"].append((now, *s))
        m = machine_cpu()
        if m is not None:
            machine.append((now, *m))
        if cangen is None and ready.exists():
            cangen = subprocess.Popen(["cangen", "vcan0", "-g", f"{args.gap_ms:g}", "-I",
                                       f"{FOREIGN_ID:X}", "-L", "8"])
            procs["cangen"] = cangen
        pid, status, ru = os.wait4(host.pid, os.WNOHANG)
        if pid:
            host.returncode = os.waitstatus_to_exitcode(status)
            host_cpu = ru.ru_utime + ru.ru_stime
            break
        if time.monotonic() - t_start > args.seconds + 600:
            host_cpu = _stop(host, signal.SIGTERM)
            break
        time.sleep(args.sample_s)
    cangen_cpu = _stop(cangen) if cangen is not None else None
    time.sleep(0.5)
    sim_cpu = _stop(sim)
    time.sleep(1.0)
    pk1 = vcan_packets()
    candump_cpu = _stop(candump)
    sim_err.close()
    host_out.close()
    host_err.close()
    lines = (out / "host.json").read_text().strip().splitlines()
    try:
        hostr = json.loads(lines[-1])
    except (IndexError, json.JSONDecodeError):
        print("soak_vcan: the host printed no result; see", out / "host.err", file=sys.stderr)
        print((out / "host.err").read_text()[-3000:], file=sys.stderr)
        return 1
    (out / "live.json").write_text(json.dumps(
        {"packets": [pk0, pk1], "samples": samples, "machine": machine,
         "cpu": [host_cpu, sim_cpu, candump_cpu, cangen_cpu]}) + "\n")
    res = analyse(out, hostr, sync_us, args)
    res["frames"]["vcan0_tx_packets_over_capture"] = pk1 - pk0
    res["frames"]["candump_lines_equal_vcan0_count"] = res["frames"]["candump_lines"] == pk1 - pk0
    t0, t1 = hostr["t0_us"] * 1e-6, hostr["t1_us"] * 1e-6
    res["cpu_s_per_wall_s"] = {}
    res["rss"] = {}
    for name, sm in samples.items():
        win = [x for x in sm if t0 - args.sample_s <= x[0] <= t1 + args.sample_s]
        if len(win) >= 2:
            res["cpu_s_per_wall_s"][name] = round((win[-1][1] - win[0][1]) /
                                                  (win[-1][0] - win[0][0]), 3)
            res["rss"][name] = rss_summary([x[2] for x in win])
            warm = [x[2] for x in win if x[0] >= t0 + 10]  # after the first move's start-up
            if len(warm) >= 2:
                res["rss"][name]["growth_after_first_10_s_mib"] = round(
                    (warm[-1] - warm[0]) / 1024, 2)
            every = max(1, round(10 / args.sample_s))  # the series, about every 10 s
            res["rss"][name]["series_mib"] = [round(x[2] / 1024, 2) for x in win[::every]]
    win = [x for x in machine if t0 - args.sample_s <= x[0] <= t1 + args.sample_s]
    if len(win) >= 2:
        res["cpu_s_per_wall_s"]["guest_busy_share"] = round(
            (win[-1][1] - win[0][1]) / (win[-1][2] - win[0][2]), 3)
    res["cpu_s_whole_run"] = {k: None if v is None else round(v, 2) for k, v in (
        ("host", host_cpu), ("hal_sim", sim_cpu), ("candump", candump_cpu),
        ("cangen", cangen_cpu))}
    res["exit_status"] = {n: p.returncode for n, p in procs.items()}
    res["out"] = str(out)
    text = json.dumps(res, indent=2)
    (out / "soak.json").write_text(text + "\n")
    print(text)
    return 0


def _spread(us: list[int]) -> dict:
    if not us:
        return {}
    return {"p50": round(percentile(us, 50) / 1000, 2), "p99": round(percentile(us, 99) / 1000, 2),
            "max": round(max(us) / 1000, 2)}


def reanalyse(folder: Path, args: argparse.Namespace) -> int:
    """The figures from a run's logs again (``--analyse DIR``): what was measured live (CPU,
    RSS, vcan0's count) is kept from its soak.json."""
    old = json.loads((folder / "soak.json").read_text())
    hostr = json.loads((folder / "host.json").read_text().strip().splitlines()[-1])
    args.seconds, args.gap_ms = old["seconds_asked"], float(old["cangen"]["command"].split()[3])
    res = analyse(folder, hostr, round(old["sync_period_ms"] * 1000), args)
    pk = old["frames"]["vcan0_tx_packets_over_capture"]
    res["frames"]["vcan0_tx_packets_over_capture"] = pk
    res["frames"]["candump_lines_equal_vcan0_count"] = res["frames"]["candump_lines"] == pk
    for k in ("cpu_s_per_wall_s", "rss", "cpu_s_whole_run", "exit_status", "out"):
        if k in old:
            res[k] = old[k]
    text = json.dumps(res, indent=2)
    (folder / "soak.json").write_text(text + "\n")
    print(text)
    return 0


def analyse(out: Path, hostr: dict, sync_us: int, args: argparse.Namespace) -> dict:
    t0, t1 = hostr["t0_us"], hostr["t1_us"]
    wire = list(read_candump(out / "wire.log"))
    kinds = count_kinds(i for _, i, _ in wire)
    syncs = [t for t, i, _ in wire if i == 0x080]
    win_sync = [t for t in syncs if t0 <= t < t1]
    wire_by_id: dict[int, list[int]] = defaultdict(list)
    for t, i, _ in wire:
        wire_by_id[i].append(t)
    # hal-sim's log, in its order: received frames with the kernel's stamp, sent ones after
    rack_sync = None
    rack_tx: dict[int, list[int | None]] = defaultdict(list)  # cob -> answered SYNC (wire t)
    rack_rx: dict[int, list[int]] = defaultdict(list)
    for t, i, _ in read_candump(out / "sim" / "candump.log"):
        if i == 0x080:
            k = nearest(syncs, t)
            rack_sync = syncs[k] if k is not None else None
            rack_rx[i].append(t)
        elif 0x181 <= i <= 0x186:
            rack_tx[i].append(rack_sync)
        else:
            rack_rx[i].append(t)
    host_rx: dict[int, list[int]] = defaultdict(list)
    host_tx: dict[int, list[int]] = defaultdict(list)  # cob -> the host's SYNC count at send
    host_sync_t: dict[int, int] = {}  # the host's SYNC number -> its kernel stamp
    bad_lines = 0
    with (out / "host.log").open() as f:
        for line in f:
            parts = line.split()
            if len(parts) != 4:
                bad_lines += 1
                continue
            d, t, k, i = parts
            t, k, i = int(t), int(k), int(i, 16)
            if d == "R":
                host_rx[i].append(t)
                if i == 0x080:
                    host_sync_t[k + 1] = t
            else:
                host_tx[i].append(k)
    for v in host_rx.values():
        v.sort()
    sync_index = {t: j for j, t in enumerate(syncs)}
    # ---- TPDOs: owed per SYNC of the window, answered by hal-sim, received by the host
    owed = 6 * len(win_sync)
    win_set = set(win_sync)
    answered = received = late = 0
    delays: list[int] = []  # us from the SYNC to its TPDO on the wire
    mismatch = {}
    for n in NODES:
        cob = 0x180 + n
        on_wire, sent = wire_by_id.get(cob, []), rack_tx.get(cob, [])
        if len(on_wire) != len(sent):
            mismatch[f"0x{cob:X}"] = {"wire": len(on_wire), "hal_sim_sent": len(sent)}
        for t, s in zip(on_wire, sent, strict=False):
            if s is None or s not in win_set:
                continue
            answered += 1
            delays.append(t - s)
            j = sync_index[s]
            if j + 1 < len(syncs) and t > syncs[j + 1]:
                late += 1
            if nearest(host_rx.get(cob, []), t) is not None:
                received += 1
    tpdo = {"owed": owed, "answered_by_hal_sim": answered, "received_by_host": received,
            "lost": owed - received, "lost_per_thousand": per_thousand(owed - received, owed),
            "not_sent_by_hal_sim_per_thousand": per_thousand(owed - answered, owed),
            "sent_not_received_by_host_per_thousand": per_thousand(answered - received, owed),
            "late": late, "late_per_thousand": per_thousand(late, answered),
            "after_its_sync_ms": _spread(delays)}
    if mismatch:
        tpdo["wire_vs_hal_sim_log_mismatch"] = mismatch
    # ---- RPDOs: sent by the host in the window against received by hal-sim
    sent_n = delivered = late_r = rpdo2 = 0
    r_delays: list[int] = []  # us from the SYNC the host answered to its RPDO2 on the wire
    for n in NODES:
        for base in (0x200, 0x300):
            cob = base + n
            on_wire, ks = wire_by_id.get(cob, []), host_tx.get(cob, [])
            rx = rack_rx.get(cob, [])
            if len(on_wire) != len(ks):
                mismatch[f"0x{cob:X}"] = {"wire": len(on_wire), "host_sent": len(ks)}
            for t, k in zip(on_wire, ks, strict=False):
                if not t0 <= t < t1:
                    continue
                sent_n += 1
                if nearest(rx, t) is not None:
                    delivered += 1
                if base == 0x300:
                    rpdo2 += 1
                    ts = host_sync_t.get(k)
                    j = None if ts is None else nearest(syncs, ts)
                    if j is not None:
                        r_delays.append(t - syncs[j])
                    if j is not None and j + 1 < len(syncs) and t > syncs[j + 1]:
                        late_r += 1
    rpdo = {"sent_by_host": sent_n, "received_by_hal_sim": delivered,
            "lost_per_thousand": per_thousand(sent_n - delivered, sent_n),
            "rpdo2_targets": rpdo2, "rpdo2_late": late_r,
            "rpdo2_late_per_thousand": per_thousand(late_r, rpdo2),
            "rpdo2_after_its_sync_ms": _spread(r_delays)}
    foreign_win = sum(1 for t in wire_by_id.get(FOREIGN_ID, []) if t0 <= t < t1)
    window_s = (t1 - t0) * 1e-6
    res = {
        "benchmark": "soak on vcan0: hal-sim (6 drives) + host + cangen + candump, processes",
        "sync_period_ms": sync_us / 1000, "seconds_asked": args.seconds,
        "window_s": round(window_s, 2),
        "moves": {k: hostr.get(k) for k in ("moves", "completed", "failures", "emcy", "lost",
                                            "unconfirmed_at_close")},
        "host_socket_rcvbuf_bytes": hostr.get("host_rcvbuf_bytes"),
        "cangen": {"command": f"cangen vcan0 -g {args.gap_ms:g} -I {FOREIGN_ID:X} -L 8",
                   "rate_asked_per_s": round(1000 / args.gap_ms, 1) if args.gap_ms else None,
                   "frames_in_window": foreign_win,
                   "rate_seen_per_s": round(foreign_win / window_s, 1) if window_s else None},
        "sync_jitter": sync_jitter(win_sync, sync_us),
        "tpdo": tpdo, "rpdo": rpdo,
        "frames": {"candump_lines": len(wire), "by_kind": kinds,
                   "sum_of_kinds": sum(kinds.values()),
                   "in_window_per_s": round(sum(1 for t, _, _ in wire if t0 <= t < t1)
                                            / window_s, 1) if window_s else None},
        "host_rusage_cpu_s": hostr.get("rusage_cpu_s"),
    }
    if bad_lines:
        res["host_log_unreadable_lines"] = bad_lines
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=120.0, help="soak length (wall s)")
    ap.add_argument("--sync-ms", type=float, default=10.0, help="SYNC period")
    ap.add_argument("--gap-ms", type=float, default=10.0, help="cangen's gap between frames")
    ap.add_argument("--move-ms", type=int, default=3000, help="each move's duration")
    ap.add_argument("--sample-s", type=float, default=2.0, help="/proc sampling period")
    ap.add_argument("--out", default=None, help="folder for the logs and soak.json")
    ap.add_argument("--host-rcvbuf", type=int, default=0,
                    help="diagnostic: set the host socket's receive buffer (bytes; 0: as "
                         "python-can leaves it, as hal-hil runs)")
    ap.add_argument("--role", default="orchestrator", choices=["orchestrator", "host"],
                    help=argparse.SUPPRESS)
    ap.add_argument("--config", help=argparse.SUPPRESS)
    ap.add_argument("--host-log", help=argparse.SUPPRESS)
    ap.add_argument("--ready", help=argparse.SUPPRESS)
    ap.add_argument("--analyse", metavar="DIR", default=None,
                    help="no run: recompute the figures from DIR's logs (needs no vcan0)")
    args = ap.parse_args(argv)
    if args.analyse:
        return reanalyse(Path(args.analyse), args)
    return host_main(args) if args.role == "host" else orchestrate(args)


if __name__ == "__main__":
    sys.exit(main())
