"""End-to-end benchmark of the embedded run (issue 11, item 3): what a user waits for.

``hal-hil run PROGRAM`` on the embedded default: the host's master and the simulated rack in
one process, on the in-process bus, in virtual time, at the config's SYNC period (10 ms). The
case is launched the way the CLI launches it (``hal_hil.embedded.EmbeddedRobot`` without a
master, then ``hal_hil.master.Master`` and ``hal_hil.cli.run``); only the run folder's summary
is left out. It reports:

* ``program``: simulated seconds per wall second of the program's run (from the drives booted,
  SYNC running and settled to the program's end), the end-to-end figure the issue targets;
* ``boot`` and ``shutdown``: their wall time (set-up: bus, rack, MuJoCo, master, NMT reset, SDO
  configuration of every drive; shutdown: stopping the drives, closing);
* ``total``: virtual over wall time of all of it, as ``hal-hil``'s summary.json counts it;
* ``per_sync_us``: wall time per SYNC of the program's run, split by where it was spent:
  ``rack`` (the rack's bus listener and its timers: drives, plant), ``wire`` (the in-process
  bus: its time loop, arbitration, delivery), ``log`` (the candump writer), ``host`` (the
  master's listener and timers: TPDOs in, SYNC and its callbacks (the runtime's servo level,
  the drivers, the inverse dynamics, the recorder), heartbeats; and the program's thread
  between its waits: the interpreter level). Taken in a run
  of its own (``split_run``), since timing every call costs some wall time itself; the clean
  runs give the real-time factors;
* ``program_cpu_per_sync_us``: the process's CPU time per SYNC (on a machine shared with other
  work, steadier than wall time; the medians and the best real-time factor are both given);
* ``max_rss_mib``: the process's peak memory (a fresh process per run);
* ``bare_mj_step_real_time_factor``: the arm model's bare physics in the same invocation (one
  simulated second per repeat), and ``program_wall_over_bare_physics``: the program run's cost
  against it (a figure that moves far less with the machine's load than the real-time factor);
* ``candump_sha256``: of the run's bus log, so that two trees can be shown to put the same
  frames on the wire.

``--against DIR`` runs the same cases, interleaved in the same invocation, with the ``hal_hil``
package of DIR first on the path (e.g. ``git archive HEAD hal_hil configs | tar -x -C DIR``:
the host as it was, with this tree's rack), and reports both and their ratios. ``--pure-too``
does the same with this checkout run as plain Python (HAL_HIL_PURE=1) as "before": the compiled
build's speed-up (``build`` names which ran on each side).
``--tree DIR`` measures DIR's packages instead of this checkout's (a tree with a fixed rack while
the rack's code changes under one's feet). ``--cprofile`` prints the program run's top
functions instead; ``--pyspy FILE`` records the run
under py-spy and sums its samples per function (``bench/profile_rack.py``'s summary).

Run:  python bench/bench_embedded.py [--program P] [--repeat 3] [--against DIR | --pure-too]
      python bench/bench_embedded.py --cprofile | --pyspy host.speedscope.json
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
PROGRAM = ROOT / "configs" / "programs" / "via_then.al"
ROBOT = ROOT / "configs" / "robot.yaml"
RACK = ROOT / "configs" / "stanford_arm.yaml"
CATEGORIES = ("host", "rack", "wire", "log")
PURE_ENV = "HAL_HIL_PURE"  # (hal_hil.compiled's; a tree measured --against may predate it)


class Split:
    """Exclusive wall time per category: a wrapped callable charges its time to its category,
    pausing the one it was called from (a rack listener inside the wire's delivery counts as
    rack, not wire). What is not inside any wrapped callable is ``host``."""

    def __init__(self) -> None:
        self.s = dict.fromkeys(CATEGORIES, 0.0)
        self._stack = ["host"]
        self._t = time.perf_counter()

    def wrap(self, category: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        pc, stack, s = time.perf_counter, self._stack, self.s

        def timed(*args: Any) -> Any:
            t = pc()
            s[stack[-1]] += t - self._t
            self._t = t
            stack.append(category)
            try:
                return fn(*args)
            finally:
                t = pc()
                s[stack.pop()] += t - self._t
                self._t = t

        return timed

    def snapshot(self) -> dict[str, float]:
        t = time.perf_counter()
        self.s[self._stack[-1]] += t - self._t
        self._t = t
        return dict(self.s)


class _Timed:
    """Stands in for ``obj`` where it is held: the ``names`` methods charge their time to
    ``category``, every other attribute is the object's own. (A compiled class's methods
    cannot be replaced on its instances; the attribute that holds the object can.)"""

    def __init__(self, obj: Any, split: Split, category: str, names: tuple[str, ...]) -> None:
        self._obj = obj
        for name in names:
            setattr(self, name, split.wrap(category, getattr(obj, name)))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._obj, name)


def instrument(embedded: Any, split: Split) -> None:
    """Wrap the rack's, the wire's, the log's and the host's entry points where they are
    held (nothing of sim_bridge or hal_hil is edited, and every caller goes through them): the
    wire's loops and sends (``run_until``, ``flush``, ``submit``, through the wire as the clock
    and both bus connections hold it) count as wire, and what they call back as whose
    callback it is: the rack's listener, the host's listener and timers (SYNC, heartbeat, the
    heartbeat watch), the log. The rack's own timer (its SYNC watchdog, free-run ticks: rare
    while SYNC-locked) fires inside the wire's loop and counts as wire."""
    arm, clock = embedded.arm, embedded.clock
    wire = arm.wire
    arm.rack_bus._hand = split.wrap("rack", arm.rack_bus._hand)  # every frame the rack gets
    arm.host_bus._hand = split.wrap("host", arm.host_bus._hand)  # every frame the host gets
    timed = _Timed(wire, split, "wire", ("run_until", "flush", "submit"))
    for holder in (clock, arm.host_bus, arm.rack_bus):
        holder.wire = timed
    wire.monitors[:] = [split.wrap("log", m) for m in wire.monitors]
    call_every = clock.call_every

    def host_timer(period_s: float, fn: Callable[[], None],
                   spin_s: float | None = None) -> Callable[[], None]:
        return call_every(period_s, split.wrap("host", fn), spin_s)

    clock.call_every = host_timer


def _leave_out_rack(embedded: Any, profiler: Any) -> None:
    """Profile the host's side only: cProfile is off inside the rack's listener and timer
    (bench/profile_rack.py profiles those)."""
    arm = embedded.arm
    depth = [0]

    def off(fn: Callable[..., Any]) -> Callable[..., Any]:
        def call(*args: Any) -> Any:
            depth[0] += 1
            if depth[0] == 1:
                profiler.disable()
            try:
                return fn(*args)
            finally:
                depth[0] -= 1
                if depth[0] == 0:
                    profiler.enable()

        return call

    arm.rack_bus._hand = off(arm.rack_bus._hand)


def _on_booted(note: Callable[[Any], None]) -> None:
    """Call ``note(master)`` when ``MotionRuntime.running`` returns: the drives are booted,
    SYNC runs and has settled; the program begins. (Wrapped from here, so that the same
    benchmark measures a tree from before it existed, ``--against``.)"""
    from hal_hil.motion import MotionRuntime

    orig = MotionRuntime.__dict__["running"].__func__

    def running(cls: type, master: Any, settle_s: float = 0.05) -> Any:
        rt = orig(cls, master, settle_s)
        note(master)
        return rt

    MotionRuntime.running = classmethod(running)  # type: ignore[method-assign]


def run_case(program: Path = PROGRAM, robot: Path = ROBOT, rack: Path = RACK,
             sync_us: int | None = None, split: bool = False, mode: str | None = None,
             profiler: Any = None) -> dict[str, Any]:
    """One embedded run of ``program``, as ``hal-hil run`` does it (stdout swallowed)."""
    from dataclasses import replace

    from hal_hil import cli
    from hal_hil.config import load_robot_config
    from hal_hil.embedded import EmbeddedRobot
    from hal_hil.language import compile_file
    from hal_hil.master import Master

    marks: list[tuple[float, float, float, int, dict[str, float] | None]] = []
    cfg = load_robot_config(robot)
    if sync_us is not None:
        cfg = replace(cfg, sync_period_us=sync_us)
    if mode is not None:
        cfg = replace(cfg, joints=tuple(replace(j, mode=mode) for j in cfg.joints))
    code = compile_file(program, cfg.joints)
    tmp = Path(tempfile.mkdtemp(prefix="bench-embedded-"))
    log = tmp / "candump.log"
    sp = Split() if split else None
    _on_booted(lambda m: marks.append((time.perf_counter(), time.process_time(), m.clock.now(),
                                       m.sync_count,
                                       sp.snapshot() if sp is not None else None)))
    out = io.StringIO()
    t0 = time.perf_counter()
    embedded = EmbeddedRobot(robot, rack=rack, candump=log, with_master=False)
    if sp is not None:
        instrument(embedded, sp)
    if profiler is not None:
        _leave_out_rack(embedded, profiler)
    clock = embedded.clock
    try:
        with contextlib.redirect_stdout(out):
            master = Master(cfg, embedded.arm.host_bus, clock)
            with master:
                if profiler is not None:
                    profiler.enable()
                rc = _program_run_for(cli.run, master, code)
                t_end, v_end, k_end = time.perf_counter(), clock.now(), master.sync_count
                cpu_end = time.process_time()
                split_end = sp.snapshot() if sp is not None else None
                if profiler is not None:
                    profiler.disable()
        t_closed, v_closed = time.perf_counter(), clock.now()
    finally:
        embedded.close()
    t_boot, cpu_boot, v_boot, k_boot, split_boot = marks[0]
    digest = hashlib.sha256(log.read_bytes()).hexdigest()
    frames = log.read_text().count("\n")
    shutil.rmtree(tmp, ignore_errors=True)
    syncs = k_end - k_boot
    prog_wall, prog_virtual = t_end - t_boot, v_end - v_boot
    res: dict[str, Any] = {
        "build": _build(),
        "exit_status": rc,
        "joints": len(cfg.joints),
        "sync_period_ms": cfg.sync_period_us / 1000,
        "program": {"virtual_s": round(prog_virtual, 3), "wall_s": round(prog_wall, 4),
                    "real_time_factor": round(prog_virtual / prog_wall, 2), "syncs": syncs,
                    "wall_per_sync_us": round(prog_wall / syncs * 1e6, 1),
                    "cpu_per_sync_us": round((cpu_end - cpu_boot) / syncs * 1e6, 1)},
        "boot": {"virtual_s": round(v_boot, 3), "wall_s": round(t_boot - t0, 4)},
        "shutdown": {"virtual_s": round(v_closed - v_end, 3),
                     "wall_s": round(t_closed - t_end, 4)},
        "total": {"virtual_s": round(v_closed, 3), "wall_s": round(t_closed - t0, 4),
                  "real_time_factor": round(v_closed / (t_closed - t0), 2)},
        "candump_frames": frames,
        "candump_sha256": digest,
        "max_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }
    if split_end is not None and split_boot is not None:
        res["per_sync_us"] = {k: round((split_end[k] - split_boot[k]) / syncs * 1e6, 1)
                              for k in CATEGORIES}
    return res


def _build() -> str:
    """Which build of the measured tree runs (a tree from before the compiled build: plain)."""
    try:
        from hal_hil.compiled import build_name
    except ImportError:
        return "plain Python"
    return build_name()


def _program_run_for(run: Callable[..., int], master: Any, code: Any) -> int:
    """``hal_hil.cli.run`` (boot, SYNC, the program). Named so that py-spy's samples inside
    it are the ones ``bench/profile_rack.py``'s ``speedscope_summary`` adds up."""
    return run(master, code, enable_timeout_s=2.0, timeout_s=600.0)


def _child(args: argparse.Namespace) -> None:
    case = json.loads(args.child)
    print(json.dumps(run_case(**{k: Path(v) if k in ("program", "robot", "rack") else v
                                 for k, v in case.items()})))


def spawn(case: dict[str, Any], tree: Path | None = None,
          extra_env: dict[str, str] | None = None) -> dict[str, Any]:
    """``run_case(**case)`` in a fresh process (its own peak memory, no warm caches), with
    ``tree``'s hal_hil first on the path when given, and ``extra_env`` set."""
    env = {**os.environ, **(extra_env or {})}
    if tree is not None:
        env["HAL_HIL_TREE"] = str(tree)
    proc = subprocess.run([sys.executable, __file__, "--child", json.dumps(case)],
                          env=env, capture_output=True, text=True, check=False)
    if proc.returncode:
        sys.exit(f"bench_embedded: case failed:\n{proc.stderr}")
    return json.loads(proc.stdout.splitlines()[-1])


def summarise(runs: list[dict[str, Any]], split: dict[str, Any]) -> dict[str, Any]:
    """Medians of the clean runs; the split run's per-SYNC split beside them."""
    def med(path: tuple[str, ...]) -> float:
        vals = []
        for r in runs:
            v: Any = r
            for p in path:
                v = v[p]
            vals.append(v)
        return round(statistics.median(vals), 4)

    first = runs[0]
    return {
        "build": first["build"],
        "runs": len(runs),
        "exit_status": sorted({r["exit_status"] for r in runs}),
        "joints": first["joints"], "sync_period_ms": first["sync_period_ms"],
        "program_virtual_s": first["program"]["virtual_s"],
        "program_syncs": first["program"]["syncs"],
        "program_real_time_factor": med(("program", "real_time_factor")),
        "program_wall_s": med(("program", "wall_s")),
        "program_wall_per_sync_us": med(("program", "wall_per_sync_us")),
        "program_real_time_factor_best": max(r["program"]["real_time_factor"] for r in runs),
        "program_cpu_per_sync_us": med(("program", "cpu_per_sync_us")),
        "boot_wall_s": med(("boot", "wall_s")),
        "shutdown_wall_s": med(("shutdown", "wall_s")),
        "total_real_time_factor": med(("total", "real_time_factor")),
        "max_rss_mib": med(("max_rss_mib",)),
        "candump_sha256": sorted({r["candump_sha256"] for r in runs}),
        "split_run": {"program_wall_per_sync_us": split["program"]["wall_per_sync_us"],
                      "per_sync_us": split["per_sync_us"]},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--program", type=Path, default=PROGRAM)
    ap.add_argument("--config", type=Path, default=ROBOT)
    ap.add_argument("--rack", type=Path, default=RACK)
    ap.add_argument("--sync-ms", type=float, default=None,
                    help="SYNC period (default: the config's, 10 ms)")
    ap.add_argument("--repeat", type=int, default=3, help="clean runs per tree")
    ap.add_argument("--against", type=Path, metavar="DIR",
                    help="also run DIR's hal_hil (the host before), interleaved")
    ap.add_argument("--tree", type=Path, metavar="DIR",
                    help="measure DIR's packages (hal_hil, and sim_bridge and firmware_model "
                         "where DIR has them) instead of this checkout's")
    ap.add_argument("--pure-too", action="store_true",
                    help="also run this checkout as plain Python (HAL_HIL_PURE=1), interleaved")
    ap.add_argument("--cprofile", action="store_true")
    ap.add_argument("--pyspy", type=Path, metavar="FILE")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        _child(args)
        return
    if args.tree is not None:  # (the children inherit it; --against overrides it for its own)
        os.environ["HAL_HIL_TREE"] = str(args.tree.resolve())
        if args.cprofile:
            sys.path.insert(0, str(args.tree.resolve()))
    case: dict[str, Any] = {"program": str(args.program), "robot": str(args.config),
                            "rack": str(args.rack),
                            "sync_us": None if args.sync_ms is None else round(args.sync_ms * 1e3)}
    if args.cprofile or args.pyspy:
        profile(case, args)
        return
    sides: dict[str, tuple[Path | None, dict[str, str]]] = {"after": (None, {})}
    if args.against is not None:
        sides = {"before": (args.against.resolve(), {}), "after": (None, {})}
    elif args.pure_too:  # "before" is this checkout as plain Python
        sides = {"before": (None, {PURE_ENV: "1"}), "after": (None, {})}
    runs: dict[str, list[dict[str, Any]]] = {k: [] for k in sides}
    from bench.bench_rack import bare_mj_step

    bare: list[float] = []
    for _ in range(args.repeat):
        bare.append(bare_mj_step(1.0, Path(case["rack"])))
        for name, (tree, env) in sides.items():
            runs[name].append(spawn(case, tree, env))
    result: dict[str, Any] = {
        name: summarise(runs[name], spawn({**case, "split": True}, tree, env))
        for name, (tree, env) in sides.items()}
    # the machine's speed in the same invocation: the arm's bare physics, and the run against it
    bare_rtf = statistics.median(bare)
    result["bare_mj_step_real_time_factor"] = round(bare_rtf, 1)
    for name in sides:
        result[name]["program_wall_over_bare_physics"] = round(
            bare_rtf / result[name]["program_real_time_factor"], 2)
    if args.pure_too and args.against is None:
        result["before_is"] = "this checkout as plain Python (HAL_HIL_PURE=1)"
    if "before" in result:
        b, a = result["before"], result["after"]
        result["after_over_before"] = {
            k: round(a[k] / b[k], 3) for k in (
                "program_real_time_factor", "program_real_time_factor_best",
                "program_wall_per_sync_us", "program_cpu_per_sync_us", "boot_wall_s",
                "total_real_time_factor", "max_rss_mib")}
        result["same_candump"] = b["candump_sha256"] == a["candump_sha256"]
    print(json.dumps(result, indent=2))


def profile(case: dict[str, Any], args: argparse.Namespace) -> None:
    """cProfile over ``cli.run`` (boot and program; the rack left out), or py-spy over a
    child process (the rack in), its
    samples inside ``_program_run_for`` summed per function by bench/profile_rack.py's
    ``speedscope_summary``."""
    if args.pyspy is not None:
        from bench.profile_rack import record_pyspy, speedscope_summary

        record_pyspy([sys.executable, __file__, "--child", json.dumps(case)], args.pyspy)

        print(json.dumps(speedscope_summary(args.pyspy, args.top), indent=2))
        return
    import cProfile
    import pstats

    prof = cProfile.Profile()
    res = run_case(**{k: Path(v) if k in ("program", "robot", "rack") else v
                      for k, v in case.items()}, profiler=prof)
    # (imported after the run: profile_rack puts this checkout first on the path)
    from bench.profile_rack import table

    stats = pstats.Stats(prof)
    total = stats.total_tt
    print(json.dumps({"case": res["program"], "profiled_s": round(total, 3),
                      "by_own_time": table(stats, 2, args.top, total),
                      "by_cumulative_time": table(stats, 3, args.top, total)}, indent=2))


if __name__ == "__main__":
    if os.environ.get("HAL_HIL_TREE"):
        sys.path.insert(0, os.environ["HAL_HIL_TREE"])
    sys.path.insert(1 if os.environ.get("HAL_HIL_TREE") else 0, str(ROOT))
    main()
