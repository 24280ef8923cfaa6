"""The joint servo law (firmware_model/servo.py) tested directly: it is pure arithmetic, so each
term, the saturation on both sides and the anti-windup are checked against hand-computed values
(a mutation run found the feed-forward sign and the negative saturation unchecked)."""

from __future__ import annotations

import pytest

from firmware_model.servo import ServoGains, ServoLaw

DT = 0.001


def law(kp=0.0, kd=0.0, ki=0.0, limit=10.0) -> ServoLaw:
    return ServoLaw(ServoGains(kp=kp, kd=kd, ki=ki, integral_limit=limit))


def test_a_fresh_law_has_no_integral_and_is_not_saturated():
    s = ServoLaw()
    assert s.integral == 0.0 and s.saturated is False
    assert s.gains == ServoGains()
    # with the default gains and no error, the output is exactly the feed-forward
    assert s.torque(1.0, 0.5, 1.0, 0.5, 3.25, 100.0, DT) == 3.25


def test_each_term_adds_with_its_sign():
    assert law(kp=100.0).torque(0.3, 0.0, 0.1, 0.0, 0.0, 1e9, DT) == pytest.approx(20.0)
    assert law(kd=10.0).torque(0.0, 2.0, 0.0, 0.5, 0.0, 1e9, DT) == pytest.approx(15.0)
    assert law().torque(0.0, 0.0, 0.0, 0.0, 4.0, 1e9, DT) == 4.0
    assert law().torque(0.0, 0.0, 0.0, 0.0, -4.0, 1e9, DT) == -4.0
    both = law(kp=100.0, kd=10.0).torque(0.3, 2.0, 0.1, 0.5, -1.0, 1e9, DT)
    assert both == pytest.approx(20.0 + 15.0 - 1.0)


def test_the_integrator_accumulates_ki_err_dt_and_adds_it():
    s = law(ki=1000.0, limit=0.5)
    first = s.torque(0.1, 0.0, 0.0, 0.0, 0.0, 1e9, DT)
    assert s.integral == pytest.approx(0.1) and first == pytest.approx(0.1)
    second = s.torque(0.1, 0.0, 0.0, 0.0, 0.0, 1e9, DT)
    assert s.integral == pytest.approx(0.2) and second == pytest.approx(0.2)


def test_the_integrator_is_clamped_on_both_sides():
    s = law(ki=1000.0, limit=0.25)
    for _ in range(10):
        s.torque(0.1, 0.0, 0.0, 0.0, 0.0, 1e9, DT)
    assert s.integral == 0.25
    for _ in range(20):
        s.torque(-0.1, 0.0, 0.0, 0.0, 0.0, 1e9, DT)
    assert s.integral == -0.25


def test_a_zero_limit_or_zero_ki_disables_the_integrator():
    s = law(ki=1000.0, limit=0.0)
    assert s.torque(0.1, 0.0, 0.0, 0.0, 0.0, 1e9, DT) == 0.0 and s.integral == 0.0
    s = law(ki=0.0, limit=10.0)
    assert s.torque(0.1, 0.0, 0.0, 0.0, 0.0, 1e9, DT) == 0.0 and s.integral == 0.0


def test_the_output_saturates_at_plus_and_minus_tau_max():
    s = law(kp=1000.0)
    assert s.torque(1.0, 0.0, 0.0, 0.0, 0.0, 50.0, DT) == 50.0 and s.saturated is True
    s = law(kp=1000.0)
    assert s.torque(-1.0, 0.0, 0.0, 0.0, 0.0, 50.0, DT) == -50.0 and s.saturated is True
    assert s.torque(0.01, 0.0, 0.0, 0.0, 0.0, 50.0, DT) == pytest.approx(10.0)
    assert s.saturated is False


def test_the_integrator_freezes_while_saturated_and_resumes_after():
    s = law(kp=1000.0, ki=1000.0, limit=10.0)
    s.torque(1.0, 0.0, 0.0, 0.0, 0.0, 50.0, DT)  # integrates once (was not saturated), saturates
    held = s.integral
    assert held == pytest.approx(1.0) and s.saturated
    for _ in range(5):
        s.torque(1.0, 0.0, 0.0, 0.0, 0.0, 50.0, DT)
    assert s.integral == held  # frozen: no wind-up
    s.torque(-1.0, 0.0, 0.0, 0.0, 0.0, 50.0, DT)  # still saturated (negative side): frozen
    assert s.integral == held and s.saturated
    s.torque(0.001, 0.0, 0.0, 0.0, 0.0, 50.0, DT)
    assert not s.saturated and s.integral == held
    s.torque(0.001, 0.0, 0.0, 0.0, 0.0, 50.0, DT)  # not saturated last time: integrates again
    assert s.integral == pytest.approx(held + 0.001)


def test_reset_clears_the_integral_and_the_saturation():
    s = law(kp=1000.0, ki=1000.0)
    s.torque(1.0, 0.0, 0.0, 0.0, 0.0, 5.0, DT)
    assert s.integral != 0.0 and s.saturated
    s.reset()
    assert s.integral == 0.0 and s.saturated is False
    assert s.torque(0.0, 0.0, 0.0, 0.0, 0.0, 5.0, DT) == 0.0


def test_an_output_exactly_at_the_limit_is_not_clipped_so_the_integrator_keeps_running():
    """Saturated means clipped: tau == tau_max passes through and does not freeze the integral."""
    s = law(kp=50.0)
    assert s.torque(1.0, 0.0, 0.0, 0.0, 0.0, 50.0, DT) == 50.0 and s.saturated is False
    assert s.torque(-1.0, 0.0, 0.0, 0.0, 0.0, 50.0, DT) == -50.0 and s.saturated is False
