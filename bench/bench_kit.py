"""Benchmark of the test kit (issue 9): what capturing every frame to a candump log costs a
run. The same program on the embedded system (virtual time) with the kit's capture
(``hal_hil.testing.start_embedded``: a candump -L log) and without (no log), alternated in one
run, best of ``--repeat``; prints JSON with both wall times and their ratio.

Run:  python bench/bench_kit.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from hal_hil.embedded import EmbeddedRobot
from hal_hil.language import compile_program
from hal_hil.motion import MotionRuntime
from hal_hil.runtime.program import ProgramRuntime
from hal_hil.testing import start_embedded

PROGRAM = """MOVE ARM TO (0.2 rad, 0.1 rad, 0.1 m, 0.2 rad, 0.2 rad, 0.2 rad)
  VIA (0.1 rad, 0.05 rad, 0.05 m, 0.1 rad, 0.1 rad, 0.1 rad) WHERE DURATION = 1 s
  WITH DURATION = 2 s;
"""


def run_once(captured: bool, folder: Path) -> tuple[float, int]:
    t0 = time.perf_counter()
    if captured:
        e = start_embedded(folder / "candump.log")
        robot, motion = e.robot, e.motion
    else:
        robot = EmbeddedRobot()
        motion = MotionRuntime.running(robot.master)
    code = compile_program(PROGRAM, "bench.al", robot.config.joints)
    ProgramRuntime(code, motion, out=lambda s: None).run(60)
    motion.shutdown()
    robot.close()
    wall = time.perf_counter() - t0
    lines = len((folder / "candump.log").read_text().splitlines()) if captured else 0
    return wall, lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    bare, kit, frames = [], [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            bare.append(run_once(False, Path(tmp))[0])
            w, frames = run_once(True, Path(tmp))
            kit.append(w)
    print(json.dumps({
        "benchmark": "the kit's candump capture on a run (embedded, virtual time, 2 s move)",
        "frames_logged": frames, "wall_s_without_log": round(min(bare), 3),
        "wall_s_with_log": round(min(kit), 3),
        "capture_cost_ratio": round(min(kit) / min(bare), 3), "repeat": args.repeat}, indent=2))


if __name__ == "__main__":
    main()
