"""The profile-position generator's crawl snap at its edges (firmware_model/profile.py): a
step that ends on the target (or past it) from at most one braking step's speed has arrived;
one from faster goes on and comes back, never braking harder than the deceleration (a mutation
run found these edges unchecked; hypothesis then found the snap stopping from 2-3 braking
steps' speed in one step, 2-3x the deceleration, which docs/protocol.md rules out). With
decel = dt = 1 every number below is exact in binary floating point."""

from __future__ import annotations

import itertools

from firmware_model.profile import Demand, profile_step


def step(d: Demand) -> bool:
    return profile_step(d, 0.0, 10.0, 1.0, 1.0, 1.0)


def test_a_step_that_ends_exactly_on_the_target_from_one_braking_step_has_arrived():
    d = Demand(-0.5, 1.0)  # brakes to 0.0 and covers exactly 0.5
    assert step(d) and d == Demand(0.0, 0.0)


def test_a_step_on_the_target_from_faster_goes_on_and_comes_back_at_the_deceleration():
    d = Demand(-1.5, 2.0)  # brakes to 1.0 and covers exactly 1.5: on the target, too fast
    assert not step(d) and d == Demand(0.0, 1.0)
    velocities = [2.0, 1.0]
    for _ in range(20):
        arrived = step(d)
        velocities.append(d.velocity)
        if arrived:
            break
    else:
        raise AssertionError("never came back")
    assert d == Demand(0.0, 0.0)
    assert all(abs(b - a) <= 1.0 for a, b in itertools.pairwise(velocities))


def test_passing_the_target_faster_than_a_crawl_goes_on_and_comes_back():
    d = Demand(-0.5, 3.5)  # brakes to 2.5: past the target, too fast to be put on it
    assert not step(d) and d == Demand(2.5, 2.5)
    for _ in range(20):
        if step(d):
            break
    else:
        raise AssertionError("never came back")
    assert d == Demand(0.0, 0.0)
