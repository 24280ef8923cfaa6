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
          [--sample N [--seed S] [--chunk 100]]
``--again`` reuses the work directory of an earlier run: the tracked files are copied over it
and mutmut re-tests only what changed (functions whose code changed; survivors of functions
that new or edited tests now reach), so killing survivors costs minutes, not the whole run.
The selection of test files lives in ``mutation_selection.json`` beside the ordering plugin
(not in mutmut's configuration), so a new test file does not make mutmut start over.
Takes about a minute per 15 mutants per child on this machine for most functions, but the
functions every test calls (the object dictionary's set-up, the drive's tick) cost up to a
minute per mutant: all of firmware_model (~4,100 mutants) is several hours of both CPUs.

``--sample N`` (with ``--again``) measures what is left as a random sample instead: the mutants
not yet checked are shuffled once with ``--seed`` (kept in ``mutation_sample.json`` in the work
directory, so later runs extend the same sample), and the first N of them are tested, ``--chunk``
at a time (mutmut runs the names it is given cheapest first, so only whole chunks keep the
checked part a uniform random sample). The report then adds an estimate of the whole score:
everything checked, plus the not-yet-checked part at the sample's kill rate, with a 95 %
(Wilson) interval. ``killed_percent`` counts every unchecked mutant as live;
``checked_killed_percent`` is the score of the checked ones. ``--report`` (with the same
``--again --sample N``) only reports on the work directory as it is.
"""

from __future__ import annotations

import argparse
import json
import math
import random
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
                  "tests/test_sdo_server_robustness.py", "tests/test_servo_law.py",
                  "tests/test_profile_generators.py", "tests/test_mutants_*.py",
                  # Left out for time, since every survivor pays the whole selection again
                  # (about 2 min a survivor with them): the garbage fuzz (10 s, asserts only
                  # that the node keeps answering; bench/fuzz_rack.py and the hypothesis
                  # fuzzers here cover it) and the MuJoCo rack tests (test_rack.py,
                  # test_plain_drive.py: sim_bridge's, 15 s). Verdicts of earlier runs with
                  # the larger selection are kept (a test that killed a mutant still does).
                  "!tests/test_node_services.py::test_garbage_frames_do_not_stop_the_node"],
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
    # the plugin runs no test for a listed equivalent; mutmut runs tests inside mutants/, and
    # the list is not in also_copy (changing mutmut's configuration would reset every verdict)
    for where in (work, work / "mutants"):
        if where.is_dir():
            shutil.copy2(EQUIVALENT, where / "mutation_equivalent.txt")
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


def run_mutmut(work: Path, children: int, names: list[str], log_mode: str = "w") -> int:
    with open(work / "mutmut-run.log", log_mode) as log:  # mutmut's own progress, if asked
        return subprocess.run([str(MUTMUT), "run", "--max-children", str(children), *names],
                              cwd=work, stdout=log, stderr=subprocess.STDOUT).returncode


def sample_order(work: Path, res: dict[str, str], seed: int) -> list[str]:
    """The not-yet-checked mutants in one random order, fixed at the first sampled run."""
    kept = work / "mutation_sample.json"
    if kept.is_file():
        return json.loads(kept.read_text())["order"]
    order = sorted(n for n, s in res.items() if s == "not checked")
    random.Random(seed).shuffle(order)
    kept.write_text(json.dumps({"seed": seed, "order": order}))
    return order


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def estimate(res: dict[str, str], order: list[str], n: int, eq: dict[str, str]) -> dict:
    """The whole score with the unchecked rest of the sampled population at the sample's rate.

    Listed equivalents are out of the score wherever they are. The sample is the checked part
    of the first ``n`` of the shuffled population, within the modules that still have
    unchecked mutants (a uniform random sample of that part as long as whole chunks ran);
    mutants checked outside it count exactly, like everything outside the population."""
    killed = ("killed", "timeout")
    population = {m for m in order if m in res and m not in eq}  # (edited functions: fewer)
    rest = [m for m in population if res[m] == "not checked"]
    modules = {m.split(".")[1] for m in rest}
    prefix = [m for m in order[:n] if m in res and m.split(".")[1] in modules]
    sample = [m for m in prefix if m not in eq and res[m] != "not checked"]
    k = sum(1 for m in sample if res[m] in killed)
    in_sample = set(sample)
    # everything else counts as it is (unchecked outside the population: not killed)
    known = [m for m, s in res.items() if m not in eq and m not in in_sample
             and (s != "not checked" or m not in population)]
    known_k = sum(1 for m in known if res[m] in killed)
    total = len(known) + len(sample) + len(rest)
    lo, hi = wilson(k, len(sample))
    pct = (lambda rate: round(100 * (known_k + k + len(rest) * rate) / total, 1)) \
        if total else None
    return {"population_when_sampled": len(population), "rest_modules": sorted(modules),
            "sampled": len(sample), "sample_equivalent": sum(1 for m in prefix if m in eq),
            "sample_killed": k,
            "sample_killed_percent": round(100 * k / len(sample), 1) if sample else None,
            "not_checked": len(rest),
            "estimated_killed_percent": pct(k / len(sample)) if pct and sample else None,
            "ci95_percent": [pct(lo), pct(hi)] if pct and sample else None}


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
    ap.add_argument("--sample", type=int, default=0,
                    help="test only N random not-yet-checked mutants, and estimate the rest")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk", type=int, default=100)
    ap.add_argument("--report", action="store_true",
                    help="only report on the work directory as it is (runs nothing)")
    args = ap.parse_args()
    t0 = time.monotonic()
    sampling = args.sample > 0
    if sampling and not (args.again and (args.work / "mutants").is_dir()):
        ap.error("--sample needs --again and the work directory of an earlier run")
    order: list[str] = []
    exit_code = 0
    if args.report:
        if sampling:
            order = json.loads((args.work / "mutation_sample.json").read_text())["order"]
    else:
        scratch_copy(args.work, args.again and (args.work / "mutants").is_dir())
        configure(args.work, TARGETS[args.target], args.only)
    if sampling and not args.report:
        # mutmut regenerates the mutants (resetting what changed) only when it runs: run it
        # first on the survivors not listed as equivalent (new tests may kill them now)
        res = results(args.work)
        eq = equivalents()
        again = [n for n, s in res.items() if s in ("survived", "no tests") and n not in eq]
        exit_code = run_mutmut(args.work, args.children, again or list(res)[:1], "a")
        order = sample_order(args.work, res, args.seed)
        population = set(order)
        # what changed since the sample was drawn (edited functions) is not in its population:
        # it is measured whole, before the sample
        outside = [n for n, s in results(args.work).items()
                   if s == "not checked" and n not in population]
        if outside:
            exit_code = run_mutmut(args.work, args.children, outside, "a")
        for i in range(0, args.sample, args.chunk):
            res = results(args.work)
            chunk = [n for n in order[i:min(i + args.chunk, args.sample)]
                     if res.get(n) == "not checked"]
            if chunk:
                exit_code = run_mutmut(args.work, args.children, chunk, "a")
    elif not args.report:
        exit_code = run_mutmut(args.work, args.children, [])
    res = results(args.work)
    eq = equivalents()
    counts: dict[str, int] = {}
    for status in res.values():
        counts[status] = counts.get(status, 0) + 1
    live = [n for n, s in res.items() if s not in ("killed", "timeout") and n not in eq]
    scored = len(res) - sum(1 for n in res if n in eq)
    checked = [n for n, s in res.items() if s != "not checked" and n not in eq]
    checked_k = sum(1 for n in checked if res[n] in ("killed", "timeout"))
    report = {"target": args.target, "only": args.only, "mutants": len(res), "counts": counts,
              "equivalent_listed": sum(1 for n in res if n in eq),
              "killed_percent": round(100 * (scored - len(live)) / scored, 1) if scored else None,
              "checked_killed_percent": round(100 * checked_k / len(checked), 2)
              if checked else None,
              "live": len(live), "mutmut_exit": exit_code,
              "wall_s": round(time.monotonic() - t0)}
    if sampling:
        report["estimate"] = estimate(res, order, args.sample, eq)
    if args.survivors:
        with open(args.survivors, "w") as f:
            for n in (n for n in live if res[n] != "not checked"):
                diff = subprocess.run([str(MUTMUT), "show", n], cwd=args.work,
                                      capture_output=True, text=True).stdout
                f.write(f"{diff}\n")
        report["survivors_file"] = str(args.survivors)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
