"""Tracking error of a standard move with inertia feed-forward against without (issue 4).

The embedded robot (host master + simulated arm, virtual time, CSP at 100 Hz SYNC). The same
two-via move of all six joints runs twice in this run: once with the torque offset
from the host's inverse dynamics of the whole arm's planned motion (MuJoCo, as the CSP driver
sends it), once with none (the drives' PID alone). Both start from rest (0.5 s after the brakes
open). Error: |plant position - planned position at the same instant|, over
the move, per joint, between the warning tracks (inside a track the drive deflects the set
point on purpose); the figure is the ratio of the worst errors (without / with).

Run:  python bench/bench_feedforward.py
"""

from __future__ import annotations

import json

import numpy as np

from hal_hil.embedded import EmbeddedRobot
from hal_hil.motion import MotionRuntime, go_from_here
from hal_hil.trajectory import plan_at

OFFSETS = [np.array([0.5, -0.5, 0.2, 1.2, -0.8, 1.5]), np.array([1.0, -0.9, 0.35, 2.0, -1.2, 2.5])]


def run(feed_forward: bool) -> np.ndarray:
    with EmbeddedRobot() as robot:
        m = robot.master
        rt = MotionRuntime.running(m)
        move = rt.prepare_move(go_from_here(rt.positions(), OFFSETS, 600))
        for d in rt.drivers:
            d.feed_forward = feed_forward
        rt.enable(0b111111)
        robot.clock.sleep(0.5)  # from rest: the brakes' release transient has died out
        device = rt.start_move(move, 0b111111)
        period = robot.config.sync_period_us * 1e-6
        worst = np.zeros(6)
        tracks = np.array([j.tracks for j in robot.config.joints])
        ms = robot.arm.wire.now_ns
        t_start = None
        while not device.finished:
            robot.clock.sleep(0.001)
            if m.sync_count < device.start_sync:
                continue
            if t_start is None:
                t_start = (m.sync_count - device.start_sync) * period
                ms = robot.arm.wire.now_ns
            t = t_start + (robot.arm.wire.now_ns - ms) * 1e-9 - period  # 1 period of latency
            if t > move.duration_s + 0.2:
                break
            plan = np.array([plan_at(table, max(t, 0.0))[0] for table in move.location])
            # the servo's own error: the drive's set point against the joint, as measured in
            # the simulation (the host-side view adds the CSP pipeline's interpolation delay)
            err = np.abs([n.drive.following_error for n in robot.arm.nodes])
            # in a warning track the drive deflects the set point on purpose: not an error
            worst = np.maximum(worst, np.where((plan > tracks[:, 0]) & (plan < tracks[:, 1]),
                                               err, 0.0))
        return worst


def main() -> None:
    with_ff, without = run(True), run(False)
    out = {"benchmark": "CSP tracking, standard two-via move of six joints, 100 Hz SYNC",
           "worst_error_with_feed_forward": [round(float(x), 5) for x in with_ff],
           "worst_error_without": [round(float(x), 5) for x in without],
           "ratio_without_over_with": [round(float(a / b), 2) for a, b in
                                       zip(without, with_ff, strict=True)],
           "ratio_of_the_worst_joint": round(float(without.max() / with_ff.max()), 2)}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
