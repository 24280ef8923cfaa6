"""The joint control block's THETA and velocity are the Kalman filter's estimates, and they are
better than the raw samples they come from (a known constant-velocity motion, noisy encoder)."""

from __future__ import annotations

import numpy as np
import pytest

from hal_hil.estimation import JointEstimator

CPU = 1000.0  # counts per rad: 1 mrad a count
DT = 0.01  # 100 Hz SYNC
V = 0.4  # rad/s


def run_constant_velocity(seed: int, n: int = 1000):
    """Truth q = 0.1 + V t; samples = truth + N(0, 1 count), quantised to counts (what a
    drive reports: the filter's R is one count squared)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    truth = 0.1 + V * t
    z = np.round((truth + rng.normal(0.0, 1.0 / CPU, n)) * CPU) / CPU
    est = JointEstimator("j", DT, CPU)
    theta, vel = np.empty(n), np.empty(n)
    for k, m in enumerate(z):
        jcb = est.update(m)
        theta[k], vel[k] = jcb.theta, jcb.velocity
    return truth, z, theta, vel


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_theta_is_closer_to_the_truth_than_the_raw_samples(seed):
    truth, z, theta, _ = run_constant_velocity(seed)
    settled = slice(100, None)  # after the first second (the filter starts at rest)
    raw_rms = np.sqrt(np.mean((z[settled] - truth[settled]) ** 2))
    est_rms = np.sqrt(np.mean((theta[settled] - truth[settled]) ** 2))
    assert raw_rms == pytest.approx(1.0 / CPU, rel=0.1)  # the noise is what we said it is
    # At least 15 % less error than the samples (0.78-0.81 of it over seeds 0-19; the white-
    # jerk model of the host's default tuning still follows a manoeuvring joint, so it cannot
    # average as hard as a constant-velocity model would). THETA = the raw sample gives 1.0.
    assert est_rms < 0.85 * raw_rms
    # and THETA is not the sample it was given
    assert np.mean(theta[settled] != z[settled]) > 0.99


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_velocity_is_far_better_than_differencing_the_samples(seed):
    _, z, _, vel = run_constant_velocity(seed)
    settled = slice(100, None)
    naive = np.concatenate([[0.0], np.diff(z) / DT])
    naive_rms = np.sqrt(np.mean((naive[settled] - V) ** 2))
    est_rms = np.sqrt(np.mean((vel[settled] - V) ** 2))
    assert naive_rms > 0.1  # differencing 1-mrad noise at 100 Hz: about 0.14 rad/s
    assert est_rms < 0.45 * naive_rms  # 0.32-0.36 of it over seeds 0-19
    assert abs(np.mean(vel[settled]) - V) < 0.01  # unbiased


def test_resting_point_is_the_filtered_theta_of_a_noisy_joint_at_rest():
    rng = np.random.default_rng(4)
    est = JointEstimator("j", DT, CPU)
    truth = 0.5
    last = None
    for k in range(400):  # a ramp to 0.5 over 1 s, then at rest, noisy samples
        q = min(k * DT * 0.5, truth)
        last = np.round((q + rng.normal(0.0, 1.0 / CPU)) * CPU) / CPU
        est.update(last)
    rest = est.mark_resting_point()
    assert rest == est.jcb.resting_point == est.jcb.theta == est.x[0]  # the filter's state
    assert rest != last  # not the last sample
    assert rest == pytest.approx(truth, abs=2.0 / CPU)
