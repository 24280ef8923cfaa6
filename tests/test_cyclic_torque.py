"""Cyclic synchronous torque (mode 10, firmware_model/modes/cyclic_torque.py) on one drive: the
torque given is 0x6071 + 0x60B2 limited by 0x6072, with no position control (no following
error); halt and quick stop ramp the joint down from its real motion and hold; a software
limit cuts torque that would drive the joint further out; a drive without the mode refuses it.
"""

from __future__ import annotations

import pytest

from firmware_model import PLAIN_PROFILE
from tests.conftest import make_rig, ticks_until

RATED = 10.0  # N m: 0x6076 default 10000 mN m


def torque_rig(**kw):
    rig = make_rig(**kw)
    rig.enable(mode=10)
    rig.master.sdo[0x1006].raw = 0  # (no SYNC monitoring: the test writes by SDO)
    return rig


def test_the_full_profile_offers_cst_in_its_eds_and_takes_it():
    rig = torque_rig()
    assert rig.master.sdo[0x6502].raw & (1 << 9)  # CiA 402: bit 9 cyclic synchronous torque
    assert rig.master.sdo[0x6061].raw == 10
    assert rig.master.sdo[0x6041].raw & 0x6F == 0x27  # Operation enabled


def test_the_torque_is_the_target_plus_the_offset_with_no_position_control():
    rig = torque_rig(damping=50.0)
    rig.write({0x6071: 200, 0x60B2: 50})  # per mille of the rated torque
    rig.run(ticks=1)
    assert rig.joint.tau == pytest.approx(0.25 * RATED)
    assert rig.master.sdo[0x6077].raw == 250
    rig.run(0.2)  # the joint moves with the torque: no servo holds it back
    assert rig.joint.q > 0.005 and rig.joint.tau == pytest.approx(0.25 * RATED)
    sw = rig.master.sdo[0x6041].raw
    assert sw & 0x1000 and not sw & 0x2000  # follows the target; no following error bit
    assert rig.master.sdo[0x60F4].raw == 0
    rig.write({0x6071: -300, 0x60B2: 0})
    rig.run(ticks=1)
    assert rig.joint.tau == pytest.approx(-0.3 * RATED)


def test_the_torque_is_limited_by_0x6072():
    rig = torque_rig()
    rig.write({0x6072: 1500, 0x6071: 30000})
    rig.run(ticks=1)
    assert rig.joint.tau == pytest.approx(1.5 * RATED)
    rig.write({0x6071: -30000})
    rig.run(ticks=1)
    assert rig.joint.tau == pytest.approx(-1.5 * RATED)


@pytest.mark.parametrize("controlword, final_state", [(0x0002, 0x40), (0x010F, 0x27)])
def test_a_quick_stop_or_halt_brings_a_spinning_joint_to_rest_on_its_position_ramp(
        controlword, final_state):
    rig = torque_rig(damping=0.1)
    rig.write({0x6071: 300})
    rig.run(0.3)
    assert rig.joint.qd > 0.2  # spinning
    rig.master.sdo[0x6040].raw = controlword
    ticks_until(rig, lambda: abs(rig.joint.qd) < 0.005, limit=3000)
    rig.run(0.2)
    assert abs(rig.joint.qd) < 0.005  # held at rest against the target torque still written
    sw = rig.master.sdo[0x6041].raw
    assert sw & 0x6F == final_state  # quick stop: on to Switch on disabled (0x605A = 2)
    if controlword == 0x010F:
        assert sw & 0x0400  # halt: bit 10 once at standstill
        assert not sw & 0x1000  # halted: the target torque is not followed
    else:
        assert rig.joint.brake_engaged


def test_past_a_software_limit_torque_that_drives_further_out_is_cut():
    rig = torque_rig(damping=20.0)
    rig.write({0x6071: 300})
    rig.run(0.3)
    q = rig.joint.q
    assert q > 0.0
    hi = rig.counts(q / 2)
    rig.master.sdo[0x607D][1].raw = -hi
    rig.master.sdo[0x607D][2].raw = hi  # the joint is now past the upper limit
    rig.run(ticks=1)
    assert rig.joint.tau == 0.0
    assert rig.master.sdo[0x6041].raw & 0x0800  # internal limit active
    rig.write({0x6071: -300})  # back in: allowed
    rig.run(ticks=1)
    assert rig.joint.tau == pytest.approx(-0.3 * RATED)


def test_a_drive_without_the_mode_refuses_it():
    rig = make_rig(profile=PLAIN_PROFILE)
    assert rig.abort_code(0x6060, None, 10) == 0x06090030
    assert rig.master.sdo[0x6061].raw == 0
