"""Joint state estimation: the seed's joint control block, kept by a Kalman filter per joint.

The drives report encoder positions in their TPDOs at the SYNC rate. For each joint a
constant-acceleration Kalman filter over (position, velocity, acceleration) turns those
quantised samples into THETA and a velocity without differentiating noise; measurement noise
about one encoder count (quantisation plus the servo's dither), process noise a white jerk
(filterpy's ``Q_discrete_white_noise``). After termination the filter's position once the joint
is at rest is the **resting point** the seed asks the host to determine.

The filter runs on every TPDO of every joint, on the bus's receive thread, so it is written out
for its one shape (three states, one scalar measurement) in plain floats: filterpy's general
``KalmanFilter`` did the same sums in about 120 us a sample (numpy's small-array overhead),
several per cent of a CPU at six joints and 100 Hz before any other work; this takes a tenth
of that. ``tests/test_estimation.py`` checks it against filterpy sample by sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field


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


class JointEstimator:
    """Kalman filter over (q, qd, qdd) fed by position samples at a fixed period."""

    def __init__(self, name: str, period_s: float, counts_per_unit: float,
                 jerk_std: float = 2.0, rest_velocity: float = 1e-3) -> None:
        if period_s <= 0 or counts_per_unit <= 0:
            raise ValueError("period and counts per unit must be positive")
        self.jcb = JointControlBlock(name)
        self.rest_velocity = rest_velocity
        self.dt = dt = period_s
        quantum = 1.0 / counts_per_unit
        # one count of noise: quantisation (q^2/12) plus the servo's own dither about a count
        self.r = max(quantum * quantum, 1e-18)
        v = jerk_std ** 2  # white jerk: filterpy's Q_discrete_white_noise(dim=3, dt, var)
        self.q = ((0.25 * dt ** 4 * v, 0.5 * dt ** 3 * v, 0.5 * dt * dt * v),
                  (0.5 * dt ** 3 * v, dt * dt * v, dt * v),
                  (0.5 * dt * dt * v, dt * v, v))
        self.x = [0.0, 0.0, 0.0]
        self.p = [[1e-6, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 100.0]]
        self._started = False

    def _predict(self) -> None:
        """x = F x, P = F P F' + Q, F the constant-acceleration transition."""
        dt, h = self.dt, 0.5 * self.dt * self.dt
        x, p, q = self.x, self.p, self.q
        x[0], x[1] = x[0] + dt * x[1] + h * x[2], x[1] + dt * x[2]
        fp = ([p[0][j] + dt * p[1][j] + h * p[2][j] for j in range(3)],
              [p[1][j] + dt * p[2][j] for j in range(3)],
              p[2])
        self.p = [[f0 + dt * f1 + h * f2 + qi[0], f1 + dt * f2 + qi[1], f2 + qi[2]]
                  for (f0, f1, f2), qi in zip(fp, q, strict=True)]

    def _correct(self, z: float) -> None:
        """A measurement of the position alone (H = [1 0 0]), in filterpy's Joseph form."""
        x, p = self.x, self.p
        s = p[0][0] + self.r
        p0 = (p[0][0], p[1][0], p[2][0])
        k = [c / s for c in p0]
        y = z - x[0]
        for i in range(3):
            x[i] += k[i] * y
        self.p = [[p[i][j] - k[i] * p0[j] - p0[i] * k[j] + s * k[i] * k[j] for j in range(3)]
                  for i in range(3)]

    def update(self, position: float) -> JointControlBlock:
        """One TPDO sample of the joint's position (SI units)."""
        if not self._started:
            self.x = [float(position), 0.0, 0.0]
            self._started = True
        else:
            self._predict()
            self._correct(float(position))
        j = self.jcb
        j.theta, j.velocity, j.acceleration = self.x
        j.samples += 1
        return j

    def at_rest(self) -> bool:
        return self._started and abs(self.jcb.velocity) < self.rest_velocity

    def mark_resting_point(self) -> float:
        """Called once the joint's move has terminated and it stands still."""
        self.jcb.resting_point = self.jcb.theta
        return self.jcb.theta
