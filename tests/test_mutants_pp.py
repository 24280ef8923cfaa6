"""Profile-position set points at the drive (firmware_model/drive.py ``_pp_new_setpoint``):
relative set points against the target while moving and the demand while idle, the one-slot
buffer of a set point given without "change immediately", and the target limited to 0x607D
(bit 11 only beyond the limit, not at it) (a mutation run found each unchecked)."""

from __future__ import annotations

import pytest

NEW, IMMEDIATE, RELATIVE = 0x10, 0x20, 0x40
RUN = 0x0F


def setpoint(rig, rad: float, bits: int = 0) -> None:
    rig.master.sdo[0x607A].raw = rig.counts(rad)
    rig.cw(RUN | NEW | bits)
    rig.cw(RUN | bits & ~NEW)  # bit 4 back to 0: ready for the next


def test_a_relative_set_point_while_idle_adds_to_where_the_demand_is(pp):
    setpoint(pp, 0.2)
    pp.run(2.0)
    assert pp.drive.demand.position == pytest.approx(0.2, abs=1e-9)
    setpoint(pp, 0.1, RELATIVE)
    pp.run(2.0)
    assert pp.drive.demand.position == pytest.approx(0.3, abs=1e-9)
    setpoint(pp, -0.25, RELATIVE)
    pp.run(2.0)
    assert pp.drive.demand.position == pytest.approx(0.05, abs=1e-9)


def test_a_relative_set_point_while_moving_adds_to_the_target(pp):
    setpoint(pp, 1.0)
    pp.run(0.2)
    setpoint(pp, 0.5, RELATIVE | IMMEDIATE)
    pp.run(6.0)
    assert pp.drive.demand.position == pytest.approx(1.5, abs=1e-9)


def test_without_change_immediately_the_next_set_point_waits_for_the_first(pp):
    setpoint(pp, 0.5)
    pp.run(0.1)
    setpoint(pp, -0.2)  # buffered (bit 5 = 0; bit 0 of the word is set, which must not count)
    peak = 0.0
    for _ in range(400):
        pp.run(0.01)
        peak = max(peak, pp.drive.demand.position)
    assert peak == pytest.approx(0.5, abs=1e-4)  # it went all the way to the first
    assert pp.drive.demand.position == pytest.approx(-0.2, abs=1e-9)  # then to the second


def test_with_change_immediately_the_new_set_point_replaces_the_move(pp):
    setpoint(pp, 0.5)
    pp.run(0.1)
    setpoint(pp, -0.2, IMMEDIATE)
    peak = 0.0
    for _ in range(400):
        pp.run(0.01)
        peak = max(peak, pp.drive.demand.position)
    assert peak < 0.1 and pp.drive.demand.position == pytest.approx(-0.2, abs=1e-9)


def test_the_target_is_limited_to_0x607d_and_bit_11_says_so_only_beyond_it(pp):
    lim = pp.counts(0.3)
    pp.master.sdo[0x607D][1].raw = -lim
    pp.master.sdo[0x607D][2].raw = lim
    setpoint(pp, 0.3)  # exactly at the limit: not limited
    pp.run(0.01)
    assert pp.drive.statusword & 0x0800 == 0
    pp.run(3.0)
    assert pp.drive.demand.position == pytest.approx(0.3, abs=1e-6)
    setpoint(pp, -0.3)  # the other limit, exactly
    pp.run(0.01)
    assert pp.drive.statusword & 0x0800 == 0
    setpoint(pp, 0.6, IMMEDIATE)  # beyond: clamped, and said
    pp.run(0.01)
    assert pp.drive.statusword & 0x0800
    pp.run(4.0)
    assert pp.drive.demand.position == pytest.approx(0.3, abs=1e-6)
