"""Per-SYNC samples of every joint while a program runs: measured position, the plan the joint
follows (where a device moves it), actual torque (where the drive maps 0x6077).

The plan is compared with what the drive reports for the same instant: in CSP the target sent
after SYNC k is latched at SYNC k + 1, reached over the next interpolation period and reported
in the TPDO after that, so the measurement at SYNC k answers the plan of SYNC k - 2; in segment
mode the drive runs its tables itself from the start SYNC (no lag). Tracking error is judged on
those pairs, the same way tests/test_host.py judges it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from hal_hil import cia402
from hal_hil.motion import MotionRuntime

CSP_LAG_PERIODS = 2


class Recorder:
    """Samples on the master's SYNC callbacks (servo level: appends only, no I/O)."""

    def __init__(self, motion: MotionRuntime,
                 progress: Callable[[float], None] | None = None) -> None:
        self.motion = motion
        self.master = m = motion.master
        self.period_s = m.cfg.sync_period_us * 1e-6
        self.names = list(motion.names)
        self.t0 = m.clock.now()
        self.times: list[float] = []
        self.actual: list[list[float]] = []
        self.planned: list[list[float]] = []  # NaN where no device moves the joint
        self.torque: list[list[float]] = []  # NaN where 0x6077 is not mapped
        self.progress = progress
        m.on_sync.append(self._sample)

    def close(self) -> None:
        if self._sample in self.master.on_sync:
            self.master.on_sync.remove(self._sample)

    def _sample(self, k: int) -> None:
        act, plan, tau = [], [], []
        for d in self.motion.drivers:
            link = d.link
            act.append(link.position)
            t = link.torque()
            tau.append(math.nan if t is None else t)
            lag = CSP_LAG_PERIODS if d.mode != cia402.Mode.SEGMENT_TABLES else 0
            s = d.plan_time(k, lag)
            plan.append(d.plan.at(s)[1] if s is not None and s >= 0 else math.nan)
        now = self.master.clock.now() - self.t0
        self.times.append(now)
        self.actual.append(act)
        self.planned.append(plan)
        self.torque.append(tau)
        if self.progress is not None:
            self.progress(now)

    def tracking(self) -> dict[str, dict[str, float]]:
        """Per joint: worst and RMS |actual - planned| over the samples with a plan (SI)."""
        out = {}
        for j, name in enumerate(self.names):
            errs = [abs(a[j] - p[j]) for a, p in zip(self.actual, self.planned, strict=True)
                    if not math.isnan(p[j])]
            out[name] = {"max": max(errs) if errs else 0.0,
                         "rms": math.sqrt(sum(e * e for e in errs) / len(errs)) if errs else 0.0,
                         "samples": len(errs)}
        return out
