"""The joint estimator: velocity from quantised positions, and the resting point."""

import numpy as np
import pytest

from hal_hil.estimation import JointEstimator
from tests.test_estimation_gain import filterpy_filter


def test_velocity_from_quantised_positions_without_differentiating_the_noise():
    cpu = 2000.0  # coarse encoder: 0.5 mrad per count
    dt = 0.01
    est = JointEstimator("j1", dt, cpu)
    rng = np.random.default_rng(1)
    t = np.arange(300) * dt
    truth_v = 0.75 * np.cos(1.5 * t)
    meas = np.floor(0.5 * np.sin(1.5 * t) * cpu + 0.5 + rng.uniform(-0.3, 0.3, t.size)) / cpu
    kalman = np.array([est.update(m).velocity for m in meas])
    naive = np.concatenate([[0.0], np.diff(meas) / dt])
    settled = slice(50, None)
    rms_k = np.sqrt(np.mean((kalman[settled] - truth_v[settled]) ** 2))
    rms_n = np.sqrt(np.mean((naive[settled] - truth_v[settled]) ** 2))
    assert np.max(np.abs(kalman[settled] - truth_v[settled])) < 0.05
    assert rms_k < 0.5 * rms_n


def test_resting_point_after_the_joint_stops():
    # exact samples: the filter settles on the joint and says it is at rest (that THETA is the
    # filter's, not the sample, and beats the samples is tests/test_mutants_estimation.py)
    est = JointEstimator("j2", 0.01, 1e5)
    for k in range(100):
        est.update(min(k, 50) * 0.01)
    assert est.at_rest()
    assert est.mark_resting_point() == pytest.approx(0.5, abs=1e-4)


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError):
        JointEstimator("x", 0.0, 100.0)


def test_the_written_out_filter_is_filterpys_kalman_filter_sample_by_sample():
    dt, cpu = 0.01, 2 ** 20 / (2 * np.pi)
    est = JointEstimator("j", dt, cpu)
    rng = np.random.default_rng(7)
    z = np.round((np.sin(np.arange(400) * 0.03) + rng.normal(0, 1e-5, 400)) * cpu) / cpu
    kf = filterpy_filter(dt, cpu, z[0])
    est.update(z[0])
    for m in z[1:]:
        kf.predict()
        kf.update(np.array([m]))
        j = est.update(m)
        # the same sums in another order: equal to rounding (acceleration is the least
        # observable state, so its rounding shows most)
        assert j.theta == pytest.approx(kf.x[0], abs=1e-12)
        assert j.velocity == pytest.approx(kf.x[1], abs=1e-9)
        assert j.acceleration == pytest.approx(kf.x[2], abs=1e-6)
    assert np.allclose(est.p, kf.P, rtol=1e-6, atol=1e-15)
