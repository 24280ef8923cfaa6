"""Benchmark of the arm's kinematics (issue 12): microseconds per frame.

Random joint vectors inside the limits of the Stanford arm (configs/stanford_arm.xml), their tool
frames by MuJoCo; then per frame: forward kinematics (MuJoCo's ``mj_kinematics``, and the closed
form), the closed-form inverse (nearest the original joints), and the numeric inverse (damped
least squares on ``mj_jacSite``) from joints 0.1 rad / 0.1 m away. Both inverses run on the same
frames in one run, so their ratio is measured side by side. Medians of ``--repeat`` passes.

Run:  python bench/bench_kinematics.py [--frames 300] [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

import numpy as np

from hal_hil.kinematics import ArmKinematics, StanfordArmIK, numeric_ik
from hal_hil.project import CONFIGS

JOINTS = ["j1_waist", "j2_shoulder", "j3_boom", "j4_wrist_roll", "j5_wrist_pitch",
          "j6_tool_roll"]


def per_call_us(fn: Callable[[int], object], n: int) -> float:
    t0 = time.perf_counter()
    for i in range(n):
        fn(i)
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    kin = ArmKinematics(CONFIGS / "stanford_arm.xml", JOINTS)
    ik = StanfordArmIK(kin)
    rng = np.random.default_rng(12)
    low = np.array([lim.low for lim in kin.limits])
    high = np.array([lim.high for lim in kin.limits])
    qs = [rng.uniform(low + 0.1, high - 0.1) for _ in range(args.frames)]
    goals = [kin.forward(q) for q in qs]
    starts = [np.clip(q + 0.1, low, high) for q in qs]
    cases: dict[str, list[float]] = {"forward_mujoco": [], "forward_closed_form": [],
                                     "inverse_closed_form": [], "inverse_numeric": []}
    errors = {"closed_form": 0.0, "numeric": 0.0}
    for _ in range(args.repeat):
        cases["forward_mujoco"].append(per_call_us(lambda i: kin.forward(qs[i]), len(qs)))
        cases["forward_closed_form"].append(per_call_us(lambda i: ik.forward(qs[i]), len(qs)))
        cases["inverse_closed_form"].append(
            per_call_us(lambda i: ik.inverse(goals[i], current=qs[i]), len(qs)))
        cases["inverse_numeric"].append(
            per_call_us(lambda i: numeric_ik(kin, goals[i], starts[i]), len(qs)))
    for i, goal in enumerate(goals):
        for key, q in (("closed_form", ik.inverse(goal, current=qs[i])),
                       ("numeric", numeric_ik(kin, goal, starts[i]))):
            errors[key] = max(errors[key], float(np.linalg.norm(kin.forward(q).position
                                                                - goal.position)))
    med = {k: round(statistics.median(v), 1) for k, v in cases.items()}
    print(json.dumps({
        "benchmark": "Stanford arm kinematics, microseconds per frame",
        "frames": args.frames, "repeat": args.repeat, "us_per_frame": med,
        "numeric_over_closed_form": round(med["inverse_numeric"] / med["inverse_closed_form"],
                                          1),
        "worst_position_error_m": {k: float(f"{v:.3g}") for k, v in errors.items()},
    }, indent=2))


if __name__ == "__main__":
    main()
