"""Benchmark of the interpreter level (hal_hil.runtime): instruction and context-switch costs,
and the latency of a software on-monitor on the embedded arm in virtual time.

Interpreter (pure logic, a fake Machine that does nothing, best of ``--repeat`` runs):

* per instruction: a tight ASSIGN/JUMP_IF_NOT loop of ``--instructions`` instructions in one
  turn (no waits), wall time over instructions executed;
* per dependent cycle: a mother that ``--cycles`` times does SPROUT; WAIT, the child only
  TERMINATE: each cycle is SPROUT, the mother's wait, the child's turn and TERMINATE, the wake and
  the mother's turn (the loop's own ASSIGN/JUMP_IF_NOT included);
* per event ping-pong: two processes, A: SIGNAL ping; WAIT_EVENT pong and B: WAIT_EVENT ping;
  SIGNAL pong, ``--cycles`` rounds (two switches a round).

Monitor latency (one run, the embedded robot, CSP at the robot config's SYNC period): a move of
j1_waist from where it is to +0.4 rad in 1 s, guarded by a wait-type monitor (WAIT_ENABLE before
START_MOVE) on THETA(j1_waist) > start + 0.2 with the immediate action STOP of the move's group.
A listener on the wire sees every frame: at each SYNC it samples the plant's own j1 position
(MuJoCo's qpos, not the encoder the host sees). From the first SYNC at which the plant is past
the threshold it counts, in SYNC periods and virtual ms, to (a) the SYNC after which the host's
quick stop controlword (RPDO1 0x201, controlword 0x0002) goes on the wire, and (b) the drive's
statusword (TPDO1 0x181) showing Quick stop active. The host's monitor reads the position the
drive reported after the previous SYNC, so (a) is at least one period by construction.

Run:  python bench/bench_runtime.py [--instructions 100000] [--cycles 20000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import re
import struct
import time

from hal_hil import cia402
from hal_hil.embedded import EmbeddedRobot
from hal_hil.motion import MotionRuntime
from hal_hil.runtime.code import Builder, Code, MonitorSpec, MoveSpec, ViaSpec
from hal_hil.runtime.interpreter import Interpreter
from hal_hil.runtime.program import ProgramRuntime
from hal_hil.runtime.scheduler import Onid, Process, Scheduler

NODE = 1  # j1_waist's node id (configs/robot.yaml)
SYNC_COB, RPDO1, TPDO1 = 0x080, 0x200 + NODE, 0x180 + NODE


def num(x: float) -> tuple:
    return ("num", x)


def var(name: str) -> tuple:
    return ("var", name)


class NullMachine:
    """The interpreter's world, doing nothing: what is measured is the interpreter and the
    scheduler alone."""

    def __init__(self, sched: Scheduler) -> None:
        self.sched = sched
        self.interp: Interpreter | None = None

    def prepare_move(self, move: int, p: Process) -> None:
        pass

    def start_move(self, move: int, p: Process) -> None:
        self.sched.adopt(p)

    def stop(self, group: str) -> None:
        pass

    def pause(self, p: Process, seconds: float) -> None:
        self.sched.suspend(p, "PAUSE")

    def print(self, text: str) -> None:
        pass

    def disabled(self, monitor: int) -> None:
        pass

    def monitor_owner(self, onid: Onid, p: Process) -> None:
        pass

    def variable(self, name: str) -> float:
        return self.interp.variables[name]

    def joint(self, quantity: str, name: str) -> float:
        return 0.0

    def now(self) -> float:
        return 0.0


def run_code(code: Code) -> tuple[float, Interpreter, Scheduler]:
    """Run ``code`` to its end on the null machine; wall seconds of the run."""
    sched = Scheduler()
    m = NullMachine(sched)
    interp = Interpreter(code, sched, m, [])
    interp.budget = 10**9
    m.interp = interp
    sched.root(code.entry)
    t0 = time.perf_counter()
    while (p := sched.dequeue()) is not None:
        interp.run(p)
    return time.perf_counter() - t0, interp, sched


def count_loop(b: Builder, n: int, body) -> None:
    """``i`` from 0 to ``n``: ASSIGN i; body; JUMP_IF_NOT (i >= n) top."""
    b.variable("i", 0.0)
    top = b.label(b.fresh("top"))
    b.emit("ASSIGN", "i", ("bin", "+", var("i"), num(1)))
    body()
    b.emit("JUMP_IF_NOT", ("bin", ">=", var("i"), num(n)), top)


def tight(n_instructions: int) -> Code:
    b = Builder("tight.al")
    count_loop(b, n_instructions // 2, lambda: None)
    b.emit("TERMINATE")
    return b.build()


def dependent_cycles(n: int) -> Code:
    b = Builder("cycles.al")

    def body() -> None:
        b.emit("SPROUT", "child")
        b.emit("WAIT")

    count_loop(b, n, body)
    b.emit("TERMINATE")
    b.label("child")
    b.emit("TERMINATE")
    return b.build()


def ping_pong(n: int) -> Code:
    b = Builder("pingpong.al")
    ping, pong = b.event("ping"), b.event("pong")
    b.variable("j", 0.0)
    b.emit("SPROUT", "b")

    def a_body() -> None:
        b.emit("SIGNAL", ping)
        b.emit("WAIT_EVENT", pong)

    count_loop(b, n, a_body)
    b.emit("WAIT")
    b.emit("TERMINATE")
    b.label("b")
    b.emit("ASSIGN", "j", ("bin", "+", var("j"), num(1)))
    b.emit("WAIT_EVENT", ping)
    b.emit("SIGNAL", pong)
    b.emit("JUMP_IF_NOT", ("bin", ">=", var("j"), num(n)), "b")
    b.emit("TERMINATE")
    return b.build()


def interpreter_costs(n_instr: int, cycles: int, repeat: int) -> dict:
    best = {"tight": float("inf"), "cycle": float("inf"), "pingpong": float("inf")}
    info = {}
    for _ in range(repeat):
        wall, interp, _ = run_code(tight(n_instr))
        best["tight"] = min(best["tight"], wall / interp.executed)
        info["tight_instructions"] = interp.executed
        wall, interp, sched = run_code(dependent_cycles(cycles))
        best["cycle"] = min(best["cycle"], wall / cycles)
        info["cycle_instructions"] = interp.executed
        info["cycle_trace_entries"] = len(sched.trace)
        wall, interp, sched = run_code(ping_pong(cycles))
        best["pingpong"] = min(best["pingpong"], wall / cycles)
        info["pingpong_instructions"] = interp.executed
        info["pingpong_switches"] = sum(1 for what, _ in sched.trace if what == "run")
    return {
        "us_per_instruction": round(best["tight"] * 1e6, 3),
        "instructions_in_tight_loop": info["tight_instructions"],
        "us_per_sprout_wait_terminate_wake_cycle": round(best["cycle"] * 1e6, 3),
        "instructions_per_cycle": round(info["cycle_instructions"] / cycles, 2),
        "us_per_signal_wait_event_round": round(best["pingpong"] * 1e6, 3),
        "us_per_switch_in_ping_pong": round(best["pingpong"] * 1e6 * cycles
                                            / info["pingpong_switches"], 3),
        "instructions_per_round": round(info["pingpong_instructions"] / cycles, 2),
        "cycles": cycles,
        "repeat": repeat,
    }


# ---- monitor latency on the embedded arm -------------------------------------------------------
def monitor_latency() -> dict:
    w0 = time.perf_counter()
    log: list[str] = []
    with EmbeddedRobot() as robot:
        arm = robot.arm
        plant = arm.plant
        qadr = int(plant.model.jnt_qposadr[plant.joint_ids[0]])
        # SYNC n (the master's count, 1-based) is syncs[n - 1]: (ns, plant j1, drive state)
        syncs: list[tuple[int, float, str]] = []
        stop_frames: list[tuple[int, int]] = []  # (the SYNC it follows, ns)
        statuswords: list[tuple[int, int, int]] = []  # (the SYNC it follows, ns, statusword)
        watching = [False]  # while the program runs (the shutdown's own quick stops are not it)

        def on_frame(msg) -> None:
            cid = msg.arbitration_id
            if cid == SYNC_COB:
                syncs.append((arm.wire.now_ns, float(plant.data.qpos[qadr]),
                              arm.nodes[0].drive.sm.state.name))
            elif not watching[0] or len(msg.data) < 2:
                return
            elif cid == RPDO1 and struct.unpack_from("<H", msg.data)[0] == cia402.QUICK_STOP:
                stop_frames.append((len(syncs), arm.wire.now_ns))
            elif cid == TPDO1:
                statuswords.append((len(syncs), arm.wire.now_ns,
                                    struct.unpack_from("<H", msg.data)[0]))

        arm.wire.monitors.append(on_frame)
        rt = MotionRuntime.running(robot.master)
        with rt:
            period_s = robot.config.sync_period_us * 1e-6
            start = rt.positions()[0]
            limit = start + 0.2
            b = Builder("bench_monitor.al")
            b.group("waist", ("j1_waist",))
            k = b.monitor(MonitorSpec("past_half", (
                "bin", ">", ("call", "THETA", (("joint", "j1_waist"),)), num(limit)),
                stop="waist", conclusion=None))
            m = b.move(MoveSpec("waist", (ViaSpec((num(start + 0.4),)),), num(1.0)))
            b.emit("WAIT_ENABLE", k, pos=(1, 1))
            b.emit("PREPARE_MOVE", m, pos=(2, 1))
            b.emit("START_MOVE", m, pos=(2, 1))
            b.emit("WAIT", pos=(2, 1))
            b.emit("TERMINATE", pos=(3, 1))
            # (the host's own check: a drive with hardware monitors would take this one)
            pr = ProgramRuntime(b.build(), rt, out=log.append, drive_monitors=False)
            first = len(syncs) + 1
            watching[0] = True
            pr.run()
            watching[0] = False
            v_end = robot.clock.now()
            start_sync = next(int(m[1]) for t in log
                              if (m := re.search(r"started on SYNC (\d+)", t)))
        wall = time.perf_counter() - w0
    cross = next(n for n in range(first, len(syncs) + 1) if syncs[n - 1][1] > limit)
    (t0, q0, _), (t1, q1, _) = syncs[cross - 2], syncs[cross - 1]
    t_cross = t0 + (t1 - t0) * (limit - q0) / (q1 - q0)  # the plant's crossing, interpolated
    stop_sync, stop_ns = stop_frames[0]
    qsa_sync, qsa_ns, sw = next(x for x in statuswords
                                if cia402.state_of(x[2]) is cia402.State.QUICK_STOP_ACTIVE)
    drive_qsa = next(n for n in range(cross, len(syncs) + 1)
                     if syncs[n - 1][2] == "QUICK_STOP_ACTIVE")
    peak = max(q for _, q, _ in syncs[first - 1:])
    return {
        "sync_period_ms": round(period_s * 1e3, 3),
        "threshold_rad": round(limit, 6),
        "move_started_on_sync": start_sync,
        "plant_past_threshold_at_sync": cross,
        "plant_at_that_sync_rad": round(q1, 6),
        "plant_crossed_ms_before_that_sync": round((t1 - t_cross) * 1e-6, 3),
        "quick_stop_sent_after_sync": stop_sync,
        "quick_stop_latency_syncs": stop_sync - cross,
        "quick_stop_latency_ms": round((stop_ns - t1) * 1e-6, 3),
        "quick_stop_latency_from_crossing_ms": round((stop_ns - t_cross) * 1e-6, 3),
        "statusword_quick_stop_active_after_sync": qsa_sync,
        "statusword_latency_syncs": qsa_sync - cross,
        "statusword_latency_ms": round((qsa_ns - t1) * 1e-6, 3),
        "statusword": f"0x{sw:04X}",
        "drive_state_quick_stop_active_by_sync": drive_qsa,
        "quick_stop_frames_while_running": len(stop_frames),
        "plant_overshoot_rad": round(peak - limit, 6),
        "instructions_executed": pr.interp.executed,
        "monitor_checks": pr.monitors.checks,
        "trace": " ".join(f"{what}:{pid}" for what, pid in pr.sched.trace),
        "program_log": log,
        "virtual_s": round(v_end, 3),
        "wall_s": round(wall, 3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instructions", type=int, default=100_000,
                    help="instructions of the tight loop")
    ap.add_argument("--cycles", type=int, default=20_000,
                    help="SPROUT/TERMINATE cycles and SIGNAL/WAIT_EVENT rounds")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    ap.add_argument("--no-arm", action="store_true", help="skip the monitor latency run")
    args = ap.parse_args()
    out = {"benchmark": "interpreter level: instruction and context-switch costs (fake "
                        "machine), software monitor latency on the embedded arm (virtual time)",
           "interpreter": interpreter_costs(args.instructions, args.cycles, args.repeat)}
    if not args.no_arm:
        out["monitor_latency"] = monitor_latency()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
