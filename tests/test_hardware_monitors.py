"""Hardware on-monitors in the drive (issue 12, item 4; docs/protocol.md "Hardware on-monitors"):
defined by SDO, enabled by their bit, checked at servo rate, the joint stopped by the drive
itself within a tick, reported by EMCY 0xFF20 + n, 0x2811 and statusword bit 15."""

from __future__ import annotations

import struct

import pytest

from firmware_model.cia402 import State
from firmware_model.hardware_monitors import ABOVE, BELOW, MAGNITUDE_ABOVE, Monitor, MonitorTable
from tests.conftest import NODE_ID, emcys, make_rig, sent

NEW, RUN = 0x10, 0x0F


def define(rig, i: int, source: int, comparison: int, threshold: int, action: int) -> None:
    rec = rig.master.sdo[0x2800 + i]
    rec[1].raw, rec[2].raw, rec[3].raw, rec[4].raw = source, comparison, threshold, action


def move_to(rig, rad: float) -> None:
    """A profile-position move (the drive is in mode 1)."""
    rig.master.sdo[0x607A].raw = rig.counts(rad)
    rig.cw(RUN | NEW)
    rig.cw(RUN)


def test_a_position_monitor_quick_stops_the_joint_within_a_tick_and_reports_it(pp):
    limit = pp.counts(0.2)
    define(pp, 0, 0x6064, ABOVE, limit, 2)
    pp.master.sdo[0x2810].raw = 0b0001
    since = len(pp.link.frames)
    move_to(pp, 1.0)
    ticks = 0
    while pp.drive.sm.state is State.OPERATION_ENABLED and ticks < 3000:
        pp.run(ticks=1)
        ticks += 1
    position = pp.node.store.getter(0x6064, 0)()
    assert pp.drive.sm.state is State.QUICK_STOP_ACTIVE
    assert limit < position < limit + pp.counts(0.01)  # stopped in the tick it crossed
    (code, _reg), = emcys(pp, since)
    assert code == 0xFF20
    data = sent(pp, 0x80 + NODE_ID, since)[0]
    number, value = struct.unpack_from("<Bi", data, 3)
    assert number == 0 and value > limit
    assert pp.master.sdo[0x2811].raw == 0b0001
    assert pp.master.sdo[0x6041].raw & 0x8000


def test_a_halt_monitor_halts_in_operation_enabled_until_it_is_disabled(pp):
    define(pp, 1, 0x6064, ABOVE, pp.counts(0.1), 1)
    pp.master.sdo[0x2810].raw = 0b0010
    move_to(pp, 0.5)
    pp.run(1.0)
    assert pp.drive.sm.state is State.OPERATION_ENABLED and pp.drive.halted
    stopped_at = pp.drive.position
    assert 0.1 < stopped_at < 0.3  # (the halt ramp of 0x605D from the crossing)
    pp.run(0.5)
    assert pp.drive.position == pytest.approx(stopped_at, abs=1e-3)  # held, not moving on
    pp.master.sdo[0x2810].raw = 0  # disabled: the halt is released, the move goes on
    assert not pp.drive.halted and pp.master.sdo[0x2811].raw == 0
    assert not pp.master.sdo[0x6041].raw & 0x8000


def test_a_report_monitor_reports_once_per_enable(pp):
    define(pp, 2, 0x6064, ABOVE, pp.counts(0.05), 0)
    pp.master.sdo[0x2810].raw = 0b0100
    since = len(pp.link.frames)
    move_to(pp, 0.3)
    pp.run(1.0)
    assert pp.drive.sm.state is State.OPERATION_ENABLED and not pp.drive.halted
    assert pp.drive.position == pytest.approx(0.3, abs=1e-3)  # the move went on
    assert [c for c, _ in emcys(pp, since)] == [0xFF22]
    pp.master.sdo[0x2810].raw = 0b0100  # already enabled: nothing (the seed: "if already on,
    pp.run(ticks=1)  # return")
    assert [c for c, _ in emcys(pp, since)] == [0xFF22]
    pp.master.sdo[0x2810].raw = 0  # disabled, then enabled while still true: trips again
    pp.master.sdo[0x2810].raw = 0b0100
    pp.run(ticks=1)
    assert [c for c, _ in emcys(pp, since)] == [0xFF22, 0xFF22]


def test_a_disabled_monitor_does_nothing():
    rig = make_rig()
    rig.enable(mode=1)
    define(rig, 0, 0x6064, ABOVE, rig.counts(0.05), 2)
    move_to(rig, 0.3)
    rig.run(1.0)
    assert rig.drive.sm.state is State.OPERATION_ENABLED
    assert rig.master.sdo[0x2811].raw == 0


def test_definitions_are_checked_and_refused_while_enabled(pp):
    assert pp.abort_code(0x2800, 1, 0x6040) == 0x06090030  # not a monitorable object
    assert pp.abort_code(0x2800, 2, 4) == 0x06090031  # comparison beyond 3
    assert pp.abort_code(0x2800, 4, 3) == 0x06090031  # action beyond 2
    assert pp.abort_code(0x2810, None, 0x10) == 0x06090031  # only 4 monitors
    define(pp, 0, 0x6077, MAGNITUDE_ABOVE, 500, 2)
    pp.master.sdo[0x2810].raw = 1
    assert pp.abort_code(0x2800, 3, 100) == 0x08000022  # redefine while enabled
    assert pp.master.sdo[0x2800][3].raw == 500
    pp.master.sdo[0x2801][3].raw = 100  # another, disabled monitor may be defined


def test_a_reset_node_disables_every_monitor_and_keeps_no_trip(pp):
    define(pp, 0, 0x6064, BELOW, 10**6, 0)  # true at once
    pp.master.sdo[0x2810].raw = 1
    pp.run(ticks=2)
    assert pp.master.sdo[0x2811].raw == 1
    pp.link.deliver(0x000, bytes([0x81, NODE_ID]))  # NMT reset node
    pp.run(ticks=2)
    assert pp.master.sdo[0x2810].raw == 0 and pp.master.sdo[0x2811].raw == 0


def test_the_table_trips_once_and_reenabling_rearms():
    value = [0]
    t = MonitorTable()
    t.monitors[0] = Monitor(0x6064, ABOVE, 5, 0, lambda: value[0])
    t.monitors[1] = Monitor(0x6064, BELOW, -5, 0, lambda: value[0])
    t.monitors[2] = Monitor(0x6064, MAGNITUDE_ABOVE, 5, 1, lambda: value[0])
    assert t.check() == []  # nothing enabled
    t.set_enabled(0b111)
    value[0] = 6
    assert t.check() == [(0, 6), (2, 6)] and t.check() == [] and t.halting()
    value[0] = -6
    assert t.check() == [(1, -6)]
    t.set_enabled(0b011)  # monitor 2 disabled: untripped, no halt
    assert t.tripped == 0b011 and not t.halting()
    t.set_enabled(0b111)
    assert t.check() == [(2, -6)]


def test_the_host_reads_from_the_eds_how_many_monitors_a_drive_has():
    import canopen

    from firmware_model import PLAIN_EDS
    from firmware_model.node import DEFAULT_EDS
    from hal_hil.drives import capabilities

    assert capabilities(canopen.import_od(str(DEFAULT_EDS), 1)).hardware_monitors == 4
    assert capabilities(canopen.import_od(str(PLAIN_EDS), 1)).hardware_monitors == 0


def test_the_decoder_names_a_monitor_trip():
    from hal_hil.decode.tables import emcy_meaning

    assert emcy_meaning(0xFF22) == ("hardware monitor 2 tripped (manufacturer-specific, "
                                    "hal-hil drive)")
