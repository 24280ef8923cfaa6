"""Cyclic synchronous position at the drive, tick by tick (firmware_model/drive.py
``_csp_interpolate`` and the steady-state tick): the demand is the cubic Hermite from the
demand at each SYNC (with its velocity) to the latched target (with the step's slope),
computed here from the Hermite basis; a late SYNC holds the target at rest; the actual values
(0x6077, 0x60F4) read during steady CSP are the servo's (a mutation run found the polynomial's
signs and the steady tick's outputs unchecked)."""

from __future__ import annotations

import pytest

from tests.conftest import make_rig

T = 0.010  # 0x60C2 default: 10 x 10^-3 s


def hermite(p0: float, v0: float, p1: float, s: float) -> tuple[float, float]:
    m0, m1 = v0 * T, p1 - p0
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    dh00, dh10 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1
    dh01, dh11 = -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    return (h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1,
            (dh00 * p0 + dh10 * m0 + dh01 * p1 + dh11 * m1) / T)


def test_the_demand_is_the_hermite_cubic_between_syncs_and_holds_when_one_is_late():
    rig = make_rig()
    rig.enable(mode=8)
    d = rig.drive
    targets = [0.01, 0.03, 0.035, 0.02]
    ticks = round(T / (d.dt_us * 1e-6))
    p0, v0 = d.position, 0.0  # the first SYNC starts from the actual position, at rest
    for target in targets:
        rig.master.sdo[0x607A].raw = rig.counts(target)
        p1 = rig.counts(target) / d.params.counts_per_unit
        rig.link.sync()
        for k in range(1, ticks + 1):
            rig.run(ticks=1)
            want_p, want_v = hermite(p0, v0, p1, k / ticks)
            assert d.demand.position == pytest.approx(want_p, abs=1e-12), (target, k)
            assert d.demand.velocity == pytest.approx(want_v, abs=1e-9), (target, k)
        assert d.demand.position == p1  # exactly the target at the period's end
        p0, v0 = p1, d.demand.velocity
    rig.run(ticks=3)  # no SYNC: held at the last target, at rest
    assert (d.demand.position, d.demand.velocity) == (p1, 0.0)


def test_actual_values_read_during_steady_csp_are_the_servos():
    rig = make_rig(gravity=3.0, pendulum=False)
    rig.enable(mode=8)
    d = rig.drive
    for i in range(30):
        rig.master.sdo[0x607A].raw = rig.counts(0.002 * i)
        rig.link.sync()
        rig.run(T)
    torque = rig.master.sdo[0x6077].raw
    assert torque == round(d.torque / d.params.rated_torque * 1000)
    assert torque != 0  # holding against the load
    fe = rig.master.sdo[0x60F4].raw
    assert fe == round(d.following_error * d.params.counts_per_unit)
    assert d.following_error == pytest.approx(d.set_point - d.position, abs=1e-12)
