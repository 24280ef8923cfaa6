"""Joint state estimation: the seed's joint control block, kept by a Kalman filter per joint.

The drives report encoder positions in their TPDOs at the SYNC rate. For each joint a
constant-acceleration Kalman filter (filterpy) over (position, velocity, acceleration) turns
those quantised samples into THETA and a velocity without differentiating noise; measurement
noise about one encoder count (quantisation plus the servo's dither), process noise a white
jerk. After termination the
filter's position once the joint is at rest is the **resting point** the seed asks the host to
determine.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter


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
        kf = KalmanFilter(dim_x=3, dim_z=1)
        dt = period_s
        kf.F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        kf.H = np.array([[1.0, 0.0, 0.0]])
        quantum = 1.0 / counts_per_unit
        # one count of noise: quantisation (q^2/12) plus the servo's own dither about a count
        kf.R = np.array([[max(quantum * quantum, 1e-18)]])
        kf.Q = Q_discrete_white_noise(dim=3, dt=dt, var=jerk_std ** 2)
        kf.P = np.diag([1e-6, 1.0, 100.0])
        self.kf = kf
        self._started = False

    def update(self, position: float) -> JointControlBlock:
        """One TPDO sample of the joint's position (SI units)."""
        kf = self.kf
        if not self._started:
            kf.x = np.array([position, 0.0, 0.0])
            self._started = True
        else:
            kf.predict()
            kf.update(np.array([position]))
        j = self.jcb
        j.theta, j.velocity, j.acceleration = (float(v) for v in kf.x)
        j.samples += 1
        return j

    def at_rest(self) -> bool:
        return self._started and abs(self.jcb.velocity) < self.rest_velocity

    def mark_resting_point(self) -> float:
        """Called once the joint's move has terminated and it stands still."""
        self.jcb.resting_point = self.jcb.theta
        return self.jcb.theta
