"""The drive's motion generators (firmware_model/profile.py) tested directly against the
trapezoid they promise: exact first steps, limits never exceeded, braking at exactly the
deceleration, arrival on the analytic tick with no overshoot and no jump, mirror symmetry, a
passed target approached again, and the stop ramp's exact stopping point (a mutation run found
most of profile_step reachable only through whole-drive tests that could not tell a wrong ramp
from a right one). The acceleration is read from the velocity, step to step."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from firmware_model.profile import Demand, profile_step, ramp_to_standstill

DT = 0.001
V_MAX, ACCEL, DECEL = 0.4, 0.5, 0.8  # all below 1: a limit taken as 1 shows


def run(d: Demand, target: float, v_max=V_MAX, accel=ACCEL, decel=DECEL, limit=20_000):
    """Steps until arrival: the list of (position, velocity) after each, the start first."""
    out = [(d.position, d.velocity)]
    for _ in range(limit):
        done = profile_step(d, target, v_max, accel, decel, DT)
        out.append((d.position, d.velocity))
        if done:
            return out
    raise AssertionError("never arrived")


def accelerations(steps) -> list[float]:
    return [(b[1] - a[1]) / DT for a, b in itertools.pairwise(steps)]


ARRIVED = 1e-12  # profile_step: within this of the target and at rest is on it


def assert_no_jump(steps, decel: float = DECEL) -> None:
    """Each step moves at most what its velocities cover, except the landing step (the last),
    which may move by what one braking step's speed covers from rest (decel dt^2: a crawl that
    reverses to land), or by ARRIVED onto the target from rest (the arrival tolerance)."""
    for k, ((p0, v0), (p1, v1)) in enumerate(itertools.pairwise(steps), start=1):
        jump = abs(p1 - p0)
        landing = k == len(steps) - 1 and v1 == 0.0
        assert jump <= max(abs(v0), abs(v1)) * DT * (1 + 1e-9) + 1e-15 or (
            landing and jump <= max(abs(v0) * DT, decel * DT * DT) * (1 + 1e-9)) or (
            jump < ARRIVED and abs(v0) < ARRIVED and v1 == 0.0), (p0, v0, p1)


def test_the_first_step_from_rest_accelerates_at_accel_exactly():
    d = Demand(0.0)
    assert profile_step(d, 1.0, V_MAX, ACCEL, DECEL, DT) is False
    assert d.velocity == pytest.approx(ACCEL * DT, rel=1e-12)
    assert d.position == pytest.approx(0.5 * ACCEL * DT * DT, rel=1e-12)


def test_a_move_from_rest_is_the_trapezoid_and_arrives_on_the_analytic_tick():
    dist = 1.0
    steps = run(Demand(0.0), dist)
    t_total = dist / V_MAX + V_MAX / (2 * ACCEL) + V_MAX / (2 * DECEL)
    assert len(steps) - 1 == round(t_total / DT)  # 3150 ticks, the last one lands
    assert steps[-1] == (dist, 0.0)
    assert steps[-2][0] < dist  # it arrived on the tick that landed it, not a tick later
    positions = [p for p, _ in steps]
    assert all(b >= a for a, b in itertools.pairwise(positions))  # monotonic: no overshoot
    assert max(positions) <= dist
    assert_no_jump(steps)
    velocities = [v for _, v in steps]
    assert max(velocities) == pytest.approx(V_MAX, rel=1e-12)
    assert all(v <= V_MAX * (1 + 1e-12) for v in velocities)
    acc = accelerations(steps)
    n_acc = round(V_MAX / ACCEL / DT)
    assert all(a == pytest.approx(ACCEL, rel=1e-9) for a in acc[:n_acc])
    cruise = [a for a, (_, v) in zip(acc, steps[1:], strict=True) if v == V_MAX]
    assert len(cruise) > 1000 and all(a == 0.0 for a in cruise[1:])
    n_dec = round(V_MAX / DECEL / DT)
    braking = acc[-n_dec:]
    assert all(a == pytest.approx(-DECEL, rel=1e-6) for a in braking), braking[:5]
    # the analytic trapezoid, within what one step of timing can move it
    t1, t3 = V_MAX / ACCEL, t_total - V_MAX / DECEL
    for k in range(0, len(steps), 97):
        t = k * DT
        if t < t1:
            ref = 0.5 * ACCEL * t * t
        elif t < t3:
            ref = 0.5 * ACCEL * t1 * t1 + V_MAX * (t - t1)
        else:
            ref = dist - 0.5 * DECEL * max(t_total - t, 0.0) ** 2
        assert steps[k][0] == pytest.approx(ref, abs=3 * V_MAX * DT), (k, t)


def test_a_move_in_the_negative_direction_is_the_mirror_image():
    up = run(Demand(0.25), 1.25)
    down = run(Demand(-0.25), -1.25)
    assert len(up) == len(down)
    for (p, v), (q, w) in zip(up, down, strict=True):
        assert q == pytest.approx(-p, abs=1e-12) and w == pytest.approx(-v, abs=1e-12)


def test_moving_away_from_the_target_brakes_at_decel_first():
    d = Demand(0.0, velocity=-0.3)
    profile_step(d, 1.0, V_MAX, ACCEL, DECEL, DT)
    assert d.velocity == pytest.approx(-0.3 + DECEL * DT, rel=1e-12)  # not ACCEL: braking
    steps = run(d, 1.0)
    assert min(p for p, _ in steps) == pytest.approx(-0.3 ** 2 / (2 * DECEL), abs=1e-3)
    assert steps[-1] == (1.0, 0.0)


@pytest.mark.parametrize("v0", [0.2, -0.2])
def test_at_the_target_but_moving_it_brakes_and_comes_back(v0):
    d = Demand(0.5, velocity=v0)
    profile_step(d, 0.5, V_MAX, ACCEL, DECEL, DT)
    assert d.velocity == pytest.approx(v0 - math.copysign(DECEL * DT, v0))
    steps = run(d, 0.5)
    far = max(abs(p - 0.5) for p, _ in steps)
    assert far == pytest.approx(0.2 ** 2 / (2 * DECEL), abs=1e-3)
    assert steps[-1] == (0.5, 0.0)


def test_a_target_moved_closer_than_the_stopping_distance_is_passed_and_approached_again():
    steps = run(Demand(0.0, velocity=V_MAX), 0.01)  # stopping distance 0.1
    assert max(p for p, _ in steps) == pytest.approx(V_MAX ** 2 / (2 * DECEL), abs=2e-3)
    assert steps[-1] == (0.01, 0.0)
    assert_no_jump(steps)


def test_at_rest_on_the_target_it_has_arrived():
    d = Demand(0.7, velocity=0.0)
    assert profile_step(d, 0.7, V_MAX, ACCEL, DECEL, DT) is True
    assert (d.position, d.velocity) == (0.7, 0.0)
    d = Demand(0.7 + 5e-13, velocity=5e-13)
    assert profile_step(d, 0.7, V_MAX, ACCEL, DECEL, DT) is True
    assert (d.position, d.velocity) == (0.7, 0.0)


def test_faster_than_v_max_toward_a_far_target_it_slows_to_v_max_at_decel():
    """0x6081 lowered mid-move: the speed comes down at the deceleration, not in one step."""
    d = Demand(0.0, velocity=0.6)
    profile_step(d, 100.0, V_MAX, ACCEL, DECEL, DT)
    assert d.velocity == pytest.approx(0.6 - DECEL * DT)
    for _ in range(round(0.2 / (DECEL * DT)) + 5):
        profile_step(d, 100.0, V_MAX, ACCEL, DECEL, DT)
    assert d.velocity == V_MAX


def test_never_faster_than_what_can_still_stop_in_the_distance_left():
    """A high acceleration with a low deceleration: without the stopping-speed bound every
    step would overshoot."""
    steps = run(Demand(0.0), 0.01, v_max=10.0, accel=100.0, decel=1.0)
    for p, v in steps[:-1]:  # after each step, it can still stop in the distance left
        assert v * v / (2 * 1.0) <= 0.01 - p + 1e-15
    assert max(p for p, _ in steps) <= 0.01
    assert steps[-1] == (0.01, 0.0)
    assert_no_jump(steps, decel=1.0)


def test_degenerate_limits_are_taken_as_tiny_not_as_one():
    d = Demand(0.0)
    profile_step(d, 1.0, 0.0, ACCEL, DECEL, DT)
    assert 0.0 < d.velocity <= 1e-12
    d = Demand(0.0)
    profile_step(d, 1.0, V_MAX, 0.0, DECEL, DT)
    assert 0.0 < d.velocity < 1e-12 * DT * 2


@settings(max_examples=60, deadline=None)
# found by hypothesis: near the target the braking alternated +-c/2 and never arrived
@example(p0=0.9188131800244836, target=-0.44597360082844495, v0=0.0, v_max=1.0,
         accel=0.9188131800244836, decel=0.1)
# found by hypothesis: a target within the arrival tolerance, from rest, is taken at once
@example(p0=0.0, target=3.281908287509807e-13, v0=8.493135017552562e-164, v_max=1.0,
         accel=1.0, decel=1.0)
# found by hypothesis: on the target at twice a braking step's speed: no landing at 2x decel
@example(p0=0.0, target=0.0, v0=0.001953125, v_max=1.0, accel=1.0, decel=1.0)
# found by hypothesis: a crawl away from the target reverses and lands in one step
@example(p0=1.192092896e-07, target=0.0, v0=1.192092896e-07, v_max=1.0, accel=1.0, decel=1.0)
@given(p0=st.floats(-2, 2), target=st.floats(-2, 2), v0=st.floats(-0.5, 0.5),
       v_max=st.floats(0.05, 2.0), accel=st.floats(0.1, 5.0), decel=st.floats(0.1, 5.0))
def test_any_move_arrives_exactly_within_its_limits(p0, target, v0, v_max, accel, decel):
    d = Demand(p0, velocity=v0)
    steps = run(d, target, v_max, accel, decel, limit=200_000)
    assert steps[-1] == (target, 0.0)
    for _, v in steps:
        assert abs(v) <= max(v_max, abs(v0)) * (1 + 1e-9)
    lo, hi = min(p0, target), max(p0, target)
    overshoot = v0 * v0 / (2 * decel) + 2 * max(v_max, abs(v0)) * DT
    assert all(lo - overshoot <= p <= hi + overshoot for p, _ in steps)
    assert_no_jump(steps, decel)
    for a in accelerations(steps):  # never harder than the larger limit (plus rounding)
        assert abs(a) <= max(accel, decel) * (1 + 1e-6) + 1e-6


# ---- the stop ramp ----------------------------------------------------------------------------
def test_a_ramp_step_decelerates_exactly():
    d = Demand(1.0, velocity=0.5)
    assert ramp_to_standstill(d, 2.0, DT) is False
    assert d.velocity == pytest.approx(0.5 - 2.0 * DT, rel=1e-12)
    assert d.position == pytest.approx(1.0 + 0.5 * DT - 0.5 * 2.0 * DT * DT, rel=1e-12)
    d = Demand(1.0, velocity=-0.5)
    ramp_to_standstill(d, 2.0, DT)
    assert d.velocity == pytest.approx(-0.5 + 2.0 * DT)
    assert d.position == pytest.approx(1.0 - 0.5 * DT + 0.5 * 2.0 * DT * DT, rel=1e-12)


def test_a_ramp_ends_at_the_exact_stopping_point():
    d = Demand(0.0, velocity=0.3)
    n = 0
    while not ramp_to_standstill(d, 1.5, DT):
        n += 1
    assert n == math.floor(0.3 / (1.5 * DT) - 1e-9)
    assert d.position == pytest.approx(0.3 ** 2 / (2 * 1.5), abs=1e-12)
    assert d.velocity == 0.0
    # the step that stops inside itself lands at the stopping point of its own velocity
    d = Demand(2.0, velocity=-0.001)
    assert ramp_to_standstill(d, 1.5, DT) is True
    assert d.position == pytest.approx(2.0 - 0.001 ** 2 / 3.0, abs=1e-15)
    assert d.velocity == 0.0
    d = Demand(2.0, velocity=1.5 * DT)  # exactly one step's worth: stops in this step
    assert ramp_to_standstill(d, 1.5, DT) is True
    assert d.position == pytest.approx(2.0 + (1.5 * DT) ** 2 / 3.0, abs=1e-15)


def test_standing_still_or_no_deceleration_stops_at_once():
    d = Demand(3.0, velocity=0.0)
    assert ramp_to_standstill(d, 1.0, DT) is True
    assert (d.position, d.velocity) == (3.0, 0.0)
    d = Demand(3.0, velocity=0.4)
    assert ramp_to_standstill(d, 0.0, DT) is True
    assert (d.position, d.velocity) == (3.0, 0.0)
    d = Demand(3.0, velocity=0.4)
    assert ramp_to_standstill(d, -1.0, DT) is True and d.velocity == 0.0
