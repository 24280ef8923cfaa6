"""The joint estimator's gain schedule (hal_hil/estimation.py): the full filter's gains up to
convergence, the converged gain after. Checked against filterpy's ``KalmanFilter`` sample by
sample, over the transient and for thousands of samples after it, and the held gain against
the steady-state gain of the discrete algebraic Riccati equation (scipy)."""

from __future__ import annotations

import numpy as np
import pytest

from hal_hil.config import load_robot_config
from hal_hil.embedded import CONFIGS
from hal_hil.estimation import JointEstimator, gain_schedule, white_jerk_q

ENCODERS = sorted({j.counts_per_unit
                   for j in load_robot_config(CONFIGS / "robot.yaml").joints})


def filterpy_filter(dt: float, cpu: float, z0: float):
    from filterpy.common import Q_discrete_white_noise
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=3, dim_z=1)
    kf.F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    kf.H = np.array([[1.0, 0.0, 0.0]])
    kf.R = np.array([[1.0 / cpu ** 2]])
    kf.Q = Q_discrete_white_noise(dim=3, dt=dt, var=4.0)
    kf.P = np.diag([1e-6, 1.0, 100.0])
    kf.x = np.array([z0, 0.0, 0.0])
    return kf


def samples(dt: float, cpu: float, n: int, seed: int = 3) -> np.ndarray:
    """A joint moving (two sines), one count of noise, quantised as a drive reports it."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    q = 0.3 * np.sin(0.7 * t) + 0.1 * np.sin(3.1 * t) + rng.normal(0.0, 1.0 / cpu, n)
    return np.round(q * cpu) / cpu


@pytest.mark.parametrize("dt", [0.001, 0.01])
@pytest.mark.parametrize("cpu", ENCODERS)
def test_estimates_are_filterpys_through_the_transient_and_after_it(cpu, dt):
    est = JointEstimator("j", dt, cpu)
    transient = len(gain_schedule(dt, est.r, 2.0))
    z = samples(dt, cpu, transient + 3000)
    kf = filterpy_filter(dt, cpu, z[0])
    est.update(z[0])
    for i, m in enumerate(z[1:], 1):
        kf.predict()
        kf.update(np.array([m]))
        gain = est.gain  # the one this sample is corrected with
        j = est.update(m)
        if i <= transient:  # the full filter's own gains
            # (the acceleration gain, the worst conditioned, drifts apart by 1e-8 in 700 samples)
            assert gain == pytest.approx(tuple(kf.K.ravel()), rel=1e-6)
        # the same sums in another order: equal to rounding (acceleration is the least
        # observable state, so its rounding shows most); after the transient filterpy's
        # recursion drifts on by its own rounding (its gain by 1e-8 relative over a few
        # thousand samples at the finest encoder), the held gain does not: the bound is that
        # drift's
        late = 1.0 if i <= transient else 10.0
        assert j.theta == pytest.approx(kf.x[0], abs=1e-12)
        assert j.velocity == pytest.approx(kf.x[1], abs=1e-9 * late)
        assert j.acceleration == pytest.approx(kf.x[2], abs=1e-6 * late)


@pytest.mark.parametrize("dt", [0.001, 0.01])
@pytest.mark.parametrize("cpu", ENCODERS)
def test_the_held_gain_is_the_steady_state_gain(cpu, dt):
    from scipy.linalg import solve_discrete_are

    r = 1.0 / cpu ** 2
    f = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    h = np.array([[1.0, 0.0, 0.0]])
    p = solve_discrete_are(f.T, h.T, np.array(white_jerk_q(dt, 2.0)), np.array([[r]]))
    k = (p @ h.T / (h @ p @ h.T + r)).ravel()
    assert gain_schedule(dt, r, 2.0)[-1] == pytest.approx(tuple(k), rel=1e-6)


def test_joints_with_the_same_period_and_encoder_share_one_schedule():
    a, b = JointEstimator("a", 0.01, 1e5), JointEstimator("b", 0.01, 1e5)
    assert a._gains is b._gains
