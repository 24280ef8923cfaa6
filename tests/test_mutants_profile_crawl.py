"""The profile-position generator's crawl snap at its edges (firmware_model/profile.py): a
step that ends on the target, or past it at up to two braking steps' speed, has arrived; one
that passes it faster goes on and comes back (a mutation run found these edges unchecked).
With decel = dt = 1 every number below is exact in binary floating point."""

from __future__ import annotations

from firmware_model.profile import Demand, profile_step


def step(position: float, velocity: float) -> tuple[bool, Demand]:
    d = Demand(position, velocity)
    return profile_step(d, 0.0, 10.0, 1.0, 1.0, 1.0), d


def test_a_step_that_ends_exactly_on_the_target_at_a_crawl_has_arrived():
    arrived, d = step(-1.5, 2.0)  # brakes to 1.0 and covers exactly 1.5
    assert arrived and d == Demand(0.0, 0.0)


def test_passing_the_target_at_exactly_two_braking_steps_speed_is_still_a_crawl():
    arrived, d = step(-0.5, 3.0)  # brakes to 2.0 = 2 c, passes by 2.0
    assert arrived and d == Demand(0.0, 0.0)


def test_passing_the_target_faster_than_a_crawl_goes_on_and_comes_back():
    arrived, d = step(-0.5, 3.5)  # brakes to 2.5 > 2 c: too fast to be put on the target
    assert not arrived and d == Demand(2.5, 2.5)
    for _ in range(20):
        if profile_step(d, 0.0, 10.0, 1.0, 1.0, 1.0):
            break
    else:
        raise AssertionError("never came back")
    assert d == Demand(0.0, 0.0)
