"""Mutation testing (issue 10, scope 6): mutmut over ``firmware_model/`` or the host's core, in a
scratch copy of the tracked files (the work tree is never touched), reporting JSON: the counts,
the score, and every survivor with its diff.

A mutant counts as killed only if a test failed (or it timed out); one that survives, or that
no test reaches, counts against the score unless ``bench/mutation_equivalent.txt`` lists it as
equivalent (one name per line, then `` -- `` and the reason). mutmut runs, per mutant, only the
tests that reached the mutated function when it measured them, so the selection below can be
generous; the end-to-end tiers are left out for time (the fault campaign, the examples), and
so are the tests that run against the wall clock or hal-sim's command line (mutmut captures
the standard streams: hal-sim's logging then writes to a closed file).

Run:  python bench/mutation.py [--target firmware|host] [--only firmware_model/brake.py]
          [--children 2] [--work /tmp/hal-hil-mutation] [--survivors FILE] [--again]
``--again`` reuses the work directory of an earlier run: the tracked files are copied over it
and mutmut re-tests only what changed (functions whose code changed; survivors of functions
that new or edited tests now reach), so killing survivors costs minutes, not the whole run.
The selection of test files lives in ``mutation_selection.json`` beside the ordering plugin
(not in mutmut's configuration), so a new test file does not make mutmut start over.
Takes about a minute per 15 mutants per child on this machine (firmware_model: ~2,600).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MUTMUT = Path(sys.executable).with_name("mutmut")
EQUIVALENT = ROOT / "bench" / "mutation_equivalent.txt"
TARGETS = {
    "firmware": {
        "source": ["firmware_model/"],
        "tests": ["tests/test_cia402_state_machine.py", "tests/test_drive_behaviour.py",
                  "tests/test_node_services.py", "tests/test_segments.py", "tests/test_eds.py",
                  "tests/test_edge_cases.py", "tests/test_swing_time.py",
                  "tests/test_sdo_server_robustness.py", "tests/test_plain_drive.py",
                  "tests/test_rack.py", "tests/test_servo_law.py",
                  "tests/test_profile_generators.py", "tests/test_mutants_*.py"],
    },
    "host": {
        "source": ["hal_hil/"],
        "only": ["hal_hil/cia402.py", "hal_hil/drives.py", "hal_hil/joint_link.py",
                 "hal_hil/trajectory.py", "hal_hil/swing_time.py", "hal_hil/tables.py",
                 "hal_hil/estimation.py", "hal_hil/can_timing.py", "hal_hil/rogue.py",
                 "hal_hil/runtime/*"],
        "tests": ["tests/test_host.py", "tests/test_host_tables.py", "tests/test_trajectory.py",
                  "tests/test_swing_time.py", "tests/test_estimation.py",
                  "tests/test_can_timing.py", "tests/test_rogue.py", "tests/test_scheduler.py",
                  "tests/test_interpreter.py", "tests/test_master_canopen.py",
                  "tests/test_mutants_*.py"],
    },
}


def equivalents() -> dict[str, str]:
    out = {}
    if EQUIVALENT.is_file():
        for line in EQUIVALENT.read_text().splitlines():
            if line.strip() and not line.startswith("#"):
                name, _, why = line.partition(" -- ")
                out[name.strip()] = why.strip()
    return out


def scratch_copy(work: Path, again: bool = False) -> None:
    if work.exists() and not again:
        shutil.rmtree(work)
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, check=True, capture_output=True,
                           text=True).stdout.split()
    for f in files:
        dst = work / f
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, dst)
    # the ordering plugin is imported by name from the directory pytest runs in
    shutil.copy2(ROOT / "bench" / "mutation_fast_first.py", work / "mutation_fast_first.py")
    # (mutation_selection.json is written by configure, into the directory mutmut runs in)


def configure(work: Path, target: dict, only: list[str]) -> None:
    (work / "mutation_selection.json").write_text(json.dumps(target["tests"]))
    tests = ["tests/"]  # narrowed by the plugin to target["tests"]
    lines = ["", "[tool.mutmut]",
             f"source_paths = {json.dumps(target['source'])}",
             f"only_mutate = {json.dumps(only or target.get('only', []))}",
             'also_copy = ["hal_hil/", "sim_bridge/", "firmware_model/", "configs/", "tools/", '
             '"mutation_fast_first.py", "mutation_selection.json"]',
             f"pytest_add_cli_args_test_selection = {json.dumps(tests)}",
             # one process imports and collects the tests once, then forks a child per
             # mutant (the default forks a bare process that imports everything again)
             'process_isolation = "forkserver"', 'forkserver_warmup = "collect"',
             'pytest_add_cli_args = ["-p", "no:cacheprovider", "-p", "mutation_fast_first", "-x", '
             '"-q", "-m", '
             '"not vcan and not realtime", "--deselect", '
             '"tests/test_plain_drive.py::test_hal_sim_serves_the_plain_arm"]']
    with open(work / "pyproject.toml", "a") as f:
        f.write("\n".join(lines) + "\n")


def results(work: Path) -> dict[str, str]:
    out = subprocess.run([str(MUTMUT), "results", "--all", "true"], cwd=work,
                         capture_output=True, text=True).stdout
    res = {}
    for line in out.splitlines():
        name, _, status = line.strip().rpartition(": ")
        if name:
            res[name] = status
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", choices=sorted(TARGETS), default="firmware")
    ap.add_argument("--only", action="append", default=[],
                    help="mutate only these files (globs), e.g. firmware_model/brake.py")
    ap.add_argument("--children", type=int, default=2)
    ap.add_argument("--work", type=Path, default=Path("/tmp/hal-hil-mutation"))
    ap.add_argument("--survivors", type=Path, help="write each survivor's diff here")
    ap.add_argument("--again", action="store_true",
                    help="re-test in the work directory of an earlier run (only what changed)")
    args = ap.parse_args()
    t0 = time.monotonic()
    scratch_copy(args.work, args.again and (args.work / "mutants").is_dir())
    configure(args.work, TARGETS[args.target], args.only)
    with open(args.work / "mutmut-run.log", "w") as log:  # mutmut's own progress, if asked
        run = subprocess.run([str(MUTMUT), "run", "--max-children", str(args.children)],
                             cwd=args.work, stdout=log, stderr=subprocess.STDOUT)
    res = results(args.work)
    eq = equivalents()
    counts: dict[str, int] = {}
    for status in res.values():
        counts[status] = counts.get(status, 0) + 1
    live = [n for n, s in res.items() if s not in ("killed", "timeout") and n not in eq]
    scored = len(res) - sum(1 for n in res if n in eq)
    report = {"target": args.target, "only": args.only, "mutants": len(res), "counts": counts,
              "equivalent_listed": sum(1 for n in res if n in eq),
              "killed_percent": round(100 * (scored - len(live)) / scored, 1) if scored else None,
              "live": len(live), "mutmut_exit": run.returncode,
              "wall_s": round(time.monotonic() - t0)}
    if args.survivors:
        with open(args.survivors, "w") as f:
            for n in live:
                diff = subprocess.run([str(MUTMUT), "show", n], cwd=args.work,
                                      capture_output=True, text=True).stdout
                f.write(f"{diff}\n")
        report["survivors_file"] = str(args.survivors)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
