"""Joint state estimation: the seed's joint control block, kept by a Kalman filter per joint.

The drives report encoder positions in their TPDOs at the SYNC rate. For each joint a
constant-acceleration Kalman filter over (position, velocity, acceleration) turns those
quantised samples into THETA and a velocity without differentiating noise; measurement noise
about one encoder count (quantisation plus the servo's dither), process noise a white jerk
(filterpy's ``Q_discrete_white_noise``). After termination the filter's position once the joint
is at rest is the **resting point** the seed asks the host to determine.

The filter runs on every TPDO of every joint, on the bus's receive thread, so its cost is per
joint and SYNC. Its covariance and gain do not depend on the samples, only on the period, the
encoder's resolution and the jerk: :func:`gain_schedule` runs the covariance recursion once per
such triple (shared by every joint that has it, e.g. the replicated arms of a bigger cell) in
the Joseph form filterpy uses, written out for the one shape (three states, one scalar
measurement) in plain floats, until the gain has converged; a sample then costs the state's
prediction and correction alone (a few multiplications). Up to convergence the estimates are
those of the full filter to the last bit (the same sums on the same numbers); after it the gain
is held at its converged value, which differs from the full recursion's by less than that
recursion's own rounding noise. ``tests/test_estimation.py`` and
``tests/test_estimation_gain.py`` check it against filterpy's ``KalmanFilter`` sample by sample
(over the transient, and for thousands of samples after it, within 1e-9).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Final

Matrix = tuple[tuple[float, float, float], tuple[float, float, float],
               tuple[float, float, float]]
Gain = tuple[float, float, float]

# the gain counts as converged once no component moves by more than this (relative) in a step,
CONVERGED: Final = 1e-10
# or once it has come within FLOOR and stopped improving for FLOOR_STEPS samples: at a very fine
# encoder the Joseph form's own rounding keeps the gain jittering (and slowly drifting) at about
# 1e-9 for good, and the recursion would never settle further
FLOOR, FLOOR_STEPS = 1e-6, 64
MAX_SCHEDULE: Final = 8192  # in any case
P0: Matrix = ((1e-6, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 100.0))


@dataclass
class JointControlBlock:
    """THETA (current joint angle), velocity, TORQUE (the torque commanded as feed-forward),
    DRIVE (the mode the drive reports) and TRAJ (the segment being followed), as the seed's
    joint control block."""

    name: str
    theta: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0
    torque: float = 0.0
    drive: str = "none"
    traj: int | None = None
    resting_point: float | None = None
    samples: int = 0
    history: list[float] = field(default_factory=list, repr=False)


def white_jerk_q(dt: float, jerk_std: float) -> Matrix:
    """filterpy's ``Q_discrete_white_noise(dim=3, dt, var=jerk_std**2)``."""
    v = jerk_std ** 2
    return ((0.25 * dt ** 4 * v, 0.5 * dt ** 3 * v, 0.5 * dt * dt * v),
            (0.5 * dt ** 3 * v, dt * dt * v, dt * v),
            (0.5 * dt * dt * v, dt * v, v))


def _predict_p(p: Matrix, dt: float, q: Matrix) -> Matrix:
    """P = F P F' + Q, F the constant-acceleration transition."""
    h = 0.5 * dt * dt
    fp = ([p[0][j] + dt * p[1][j] + h * p[2][j] for j in range(3)],
          [p[1][j] + dt * p[2][j] for j in range(3)],
          p[2])
    return tuple((f0 + dt * f1 + h * f2 + qi[0], f1 + dt * f2 + qi[1], f2 + qi[2])
                 for (f0, f1, f2), qi in zip(fp, q, strict=True))  # type: ignore[return-value]


def _correct_p(p: Matrix, r: float) -> tuple[Gain, Matrix]:
    """The gain for a measurement of the position alone (H = [1 0 0]) and the covariance
    after it, in filterpy's Joseph form."""
    s = p[0][0] + r
    p0 = (p[0][0], p[1][0], p[2][0])
    k = (p0[0] / s, p0[1] / s, p0[2] / s)
    return k, tuple(tuple(p[i][j] - k[i] * p0[j] - p0[i] * k[j] + s * k[i] * k[j]
                          for j in range(3)) for i in range(3))  # type: ignore[return-value]


@lru_cache(maxsize=64)
def gain_schedule(dt: float, r: float, jerk_std: float) -> tuple[Gain, ...]:
    """The gain of each sample after the first (index 0: the second sample), up to and
    including the one at which it has converged (``CONVERGED``, ``FLOOR``); from there on the
    last entry holds."""
    q = white_jerk_q(dt, jerk_std)
    p = P0
    gains: list[Gain] = []
    best, since = 1.0, 0
    while len(gains) < MAX_SCHEDULE:
        k, p = _correct_p(_predict_p(p, dt, q), r)
        gains.append(k)
        if len(gains) == 1:
            continue
        change = max(abs(a - b) / abs(b) if b else abs(a)
                     for a, b in zip(k, gains[-2], strict=True))
        if change <= CONVERGED:
            break
        best, since = (change, 0) if change < best else (best, since + 1)
        if best < FLOOR and since >= FLOOR_STEPS:
            break
    return tuple(gains)


def covariance_after(n: int, dt: float, r: float, jerk_std: float) -> Matrix:
    """The full recursion's covariance after ``n`` corrections (diagnostics and tests: the
    filter itself needs only the gains)."""
    q = white_jerk_q(dt, jerk_std)
    p = P0
    for _ in range(n):
        p = _correct_p(_predict_p(p, dt, q), r)[1]
    return p


class JointEstimator:
    """Kalman filter over (q, qd, qdd) fed by position samples at a fixed period."""

    def __init__(self, name: str, period_s: float, counts_per_unit: float,
                 jerk_std: float = 2.0, rest_velocity: float = 1e-3) -> None:
        if period_s <= 0 or counts_per_unit <= 0:
            raise ValueError("period and counts per unit must be positive")
        self.jcb = JointControlBlock(name)
        self.rest_velocity = rest_velocity
        self.dt = period_s
        self._h = 0.5 * period_s * period_s
        quantum = 1.0 / counts_per_unit
        # one count of noise: quantisation (q^2/12) plus the servo's own dither about a count
        self.r = max(quantum * quantum, 1e-18)
        self.jerk_std = jerk_std
        self._gains = gain_schedule(period_s, self.r, jerk_std)
        self._steady = self._gains[-1]
        self._n = 0  # corrections done
        self.x = [0.0, 0.0, 0.0]
        self._started = False

    @property
    def p(self) -> Matrix:
        """The full recursion's covariance after the samples so far (it does not depend on
        their values; recomputed on each call, for diagnostics)."""
        return covariance_after(self._n, self.dt, self.r, self.jerk_std)

    @property
    def gain(self) -> Gain:
        """The gain the next sample is corrected with."""
        n = self._n
        return self._gains[n] if n < len(self._gains) else self._steady

    def update(self, position: float) -> JointControlBlock:
        """One TPDO sample of the joint's position (SI units)."""
        z = float(position)
        x = self.x
        if not self._started:
            x[0], x[1], x[2] = z, 0.0, 0.0
            self._started = True
        else:
            dt, h = self.dt, self._h
            k0, k1, k2 = self.gain
            self._n += 1
            # predict (x = F x), then correct with the position alone (H = [1 0 0])
            x0 = x[0] + dt * x[1] + h * x[2]
            x1 = x[1] + dt * x[2]
            y = z - x0
            x[0], x[1], x[2] = x0 + k0 * y, x1 + k1 * y, x[2] + k2 * y
        j = self.jcb
        j.theta, j.velocity, j.acceleration = x
        j.samples += 1
        return j

    def at_rest(self) -> bool:
        return self._started and abs(self.jcb.velocity) < self.rest_velocity

    def mark_resting_point(self) -> float:
        """Called once the joint's move has terminated and it stands still."""
        self.jcb.resting_point = self.jcb.theta
        return self.jcb.theta
