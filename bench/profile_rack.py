"""Where the rack's time goes (issue 11): cProfile over bench_rack's measured loop.

The same case as ``bench/bench_rack.py`` (six joints, 1 kHz servo and physics, CSP, the
in-process bus in virtual time), run under cProfile for the measured part only. Prints JSON:
the case's real-time factor (lower than bench_rack's: cProfile costs), then the functions
with the most own time and the most cumulative time, each as seconds and a share of the
profiled wall time. ``--pyspy FILE`` instead re-runs the case under py-spy (a sampling
profiler, far less distortion than cProfile) and writes its speedscope profile to FILE; it needs
the ``py-spy`` program and ptrace permission.

Run:  python bench/profile_rack.py [--sync-ms 10] [--fitted] [--seconds 3] [--top 25]
      python bench/profile_rack.py --pyspy rack.speedscope.json
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import shutil
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.bench_rack import run_case


def table(stats: pstats.Stats, key: int, top: int, total: float) -> list[dict]:
    rows = sorted(stats.stats.items(), key=lambda kv: kv[1][key], reverse=True)[:top]
    out = []
    for (path, line, name), (_cc, calls, tt, ct, _callers) in rows:
        where = f"{Path(path).name}:{line}" if line else path
        out.append({"function": f"{where} {name}", "calls": calls, "own_s": round(tt, 3),
                    "cumulative_s": round(ct, 3),
                    "share": round((tt if key == 2 else ct) / total, 3)})
    return out


def record_pyspy(child: list[str], out: Path) -> None:
    """Run ``child`` (a command line) under py-spy at 1 kHz, its speedscope profile to ``out``;
    exits with py-spy's status if it fails."""
    exe = shutil.which("py-spy") or str(Path(sys.executable).parent / "py-spy")
    if not Path(exe).exists():
        sys.exit("py-spy is not installed (pip install py-spy)")
    rc = subprocess.run([exe, "record", "--format", "speedscope", "--rate", "1000",
                         "-o", str(out), "--", *child], stdout=subprocess.DEVNULL).returncode
    if rc:
        sys.exit(rc)


def speedscope_summary(path: Path, top: int) -> dict:
    """Own and inclusive shares per function of the samples taken inside the bus's run loop
    (``run_for``: the measured run and its 0.2 s warm-up; imports and set-up left out), from
    py-spy's speedscope file."""
    doc = json.loads(path.read_text())
    # py-spy names a frame per line: add a function's lines up
    frames = [f"{Path(f.get('file', '')).name} {f['name']}" for f in doc["shared"]["frames"]]
    own: dict[str, int] = {}
    incl: dict[str, int] = {}
    n = 0
    for prof in doc["profiles"]:
        for stack in prof["samples"]:
            if not any(frames[i].endswith("run_for") for i in stack):
                continue
            n += 1
            own[frames[stack[-1]]] = own.get(frames[stack[-1]], 0) + 1
            for name in {frames[i] for i in stack}:
                incl[name] = incl.get(name, 0) + 1

    def rank(d: dict[str, int]) -> list[dict]:
        return [{"function": k, "share": round(v / n, 3)}
                for k, v in sorted(d.items(), key=lambda kv: -kv[1])[:top]]

    return {"samples": n, "by_own_samples": rank(own), "by_inclusive_samples": rank(incl)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sync-ms", type=float, default=10.0)
    ap.add_argument("--fitted", action="store_true", help="the layout that fits 1 Mbit/s at 1 ms")
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds profiled")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--pyspy", type=Path, help="write a py-spy speedscope profile here instead")
    ap.add_argument("--bare", action="store_true", help=argparse.SUPPRESS)  # (py-spy's child)
    args = ap.parse_args()
    sync_us = round(args.sync_ms * 1000)
    if args.bare:
        print(json.dumps(run_case(sync_us, args.seconds, args.fitted)))
        return
    if args.pyspy is not None:
        child = [sys.executable, __file__, "--bare", "--sync-ms", str(args.sync_ms),
                 "--seconds", str(args.seconds)] + (["--fitted"] if args.fitted else [])
        record_pyspy(child, args.pyspy)
        print(json.dumps(speedscope_summary(args.pyspy, args.top), indent=2))
        return
    prof = cProfile.Profile()
    case = run_case(sync_us, args.seconds, args.fitted, profiler=prof)
    stats = pstats.Stats(prof)
    total = stats.total_tt
    print(json.dumps({
        "case": case,
        "profiled_s": round(total, 3),
        "by_own_time": table(stats, 2, args.top, total),
        "by_cumulative_time": table(stats, 3, args.top, total),
    }, indent=2))


if __name__ == "__main__":
    main()
