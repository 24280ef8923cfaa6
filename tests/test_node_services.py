"""CiA 301 services of the node, in virtual time: NMT, heartbeat, SYNC, PDO, EMCY, SDO aborts."""

from __future__ import annotations

import itertools
import struct

import canopen
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_model.cia402 import State
from tests.conftest import NODE_ID, make_rig, sent

SDO_RX = 0x600 + NODE_ID


def mark(rig) -> int:
    return len(rig.link.frames)


def test_boot_up_then_switch_on_disabled_by_itself(rig):
    _t, can_id, data = rig.link.frames[0]
    assert (can_id, data) == (0x700 + NODE_ID, b"\x00")
    assert rig.node.nmt.state == 0x7F
    assert rig.master.sdo[0x6041].raw & 0x4F == 0x40  # no controlword was needed
    assert rig.master.sdo[0x1000].raw == 0x00020192


def test_pdos_only_in_operational(rig):
    m = mark(rig)
    rig.run(0.05, sync_period_us=10_000)
    assert sent(rig, 0x180 + NODE_ID, m) == []
    rig.link.deliver(0x000, bytes([0x01, NODE_ID]))
    m = mark(rig)
    rig.run(0.05, sync_period_us=10_000)
    tpdos = sent(rig, 0x180 + NODE_ID, m)
    assert len(tpdos) == 5
    sw, _pos, _mode = struct.unpack("<HiB", tpdos[-1][:7])
    assert sw & 0x4F == 0x40 and sw & 0x0200  # remote bit once operational
    rig.link.deliver(0x000, bytes([0x02, 0]))  # stop (broadcast)
    m = mark(rig)
    rig.run(0.05, sync_period_us=10_000)
    assert sent(rig, 0x180 + NODE_ID, m) == []
    rig.link.deliver(SDO_RX, bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0]))
    assert sent(rig, 0x580 + NODE_ID, m) == []  # no SDO in stopped
    rig.link.deliver(0x000, bytes([0x80, NODE_ID]))
    assert rig.master.sdo[0x1000].raw == 0x00020192


def test_reset_communication_and_reset_node(rig):
    rig.master.sdo[0x1017].raw = 100
    rig.master.sdo[0x2400][1].raw = 123.0
    rig.master.sdo[0x605A].raw = 6
    m = mark(rig)
    rig.link.deliver(0x000, bytes([0x82, NODE_ID]))
    assert sent(rig, 0x700 + NODE_ID, m) == [b"\x00"]
    assert rig.master.sdo[0x1017].raw == 0  # communication objects restored
    assert rig.master.sdo[0x2400][1].raw == 123.0  # application objects kept
    assert rig.master.sdo[0x605A].raw == 6
    rig.link.deliver(0x000, bytes([0x81, NODE_ID]))
    assert rig.master.sdo[0x2400][1].raw == 2000.0  # everything back to the EDS defaults
    assert rig.master.sdo[0x605A].raw == 2
    assert rig.node.drive.sm.state == State.NOT_READY_TO_SWITCH_ON
    rig.run(ticks=1)
    assert rig.node.drive.sm.state == State.SWITCH_ON_DISABLED


def test_heartbeat_producer(rig):
    rig.master.sdo[0x1017].raw = 100
    m = mark(rig)
    rig.run(1.0)
    beats = [(t, d) for t, c, d in rig.link.frames[m:] if c == 0x700 + NODE_ID]
    assert len(beats) == 10 and all(d == b"\x7f" for _, d in beats)
    assert {b[0] - a[0] for a, b in itertools.pairwise(beats)} == {100_000}


def test_lost_master_heartbeat_faults_the_drive_per_0x6007(rig):
    rig.master.sdo[0x1016][1].raw = (0x7F << 16) | 50
    rig.enable()
    rig.run(0.5)  # no heartbeat seen yet: not monitored
    assert rig.drive.sm.state == State.OPERATION_ENABLED
    for _ in range(5):
        rig.link.deliver(0x77F, b"\x05")
        rig.run(0.03)
    assert rig.drive.sm.state == State.OPERATION_ENABLED
    m = mark(rig)
    rig.run(0.2)
    emcy = sent(rig, 0x80 + NODE_ID, m)
    assert emcy and struct.unpack_from("<H", emcy[0])[0] == 0x8130
    assert emcy[0][2] & 0x11 == 0x11  # generic + communication
    assert rig.drive.sm.state == State.FAULT


@pytest.mark.parametrize(("option", "path", "state"), [
    (0, [], State.OPERATION_ENABLED),  # EMCY only
    (2, [9], State.SWITCH_ON_DISABLED),  # disable voltage: straight to Switch on disabled
    (3, [11, 12], State.SWITCH_ON_DISABLED),  # quick stop: through Quick stop active (0x605A 2)
])
def test_heartbeat_loss_options(option, path, state):
    rig = make_rig()
    rig.master.sdo[0x6007].raw = option
    rig.master.sdo[0x1016][1].raw = (0x7F << 16) | 50
    rig.enable()
    before = len(rig.drive.sm.transitions)
    rig.link.deliver(0x77F, b"\x05")
    rig.run(0.5)
    assert rig.drive.sm.transitions[before:] == path
    assert rig.drive.sm.state == state


def test_sync_rpdo_applies_at_next_sync_and_event_rpdo_at_once(rig):
    rig.link.deliver(0x000, bytes([0x01, NODE_ID]))
    rig.link.deliver(0x300 + NODE_ID, struct.pack("<ih", 12345, 0))  # RPDO2, type 1
    assert rig.master.sdo[0x607A].raw == 0
    rig.link.sync()
    assert rig.master.sdo[0x607A].raw == 12345
    rig.link.deliver(0x200 + NODE_ID, struct.pack("<Hb", 0x06, 0))  # RPDO1, type 255
    rig.run(ticks=1)
    assert rig.drive.sm.state == State.READY_TO_SWITCH_ON


def test_rpdo_with_wrong_length_or_refused_value_raises_emcy_and_keeps_state(rig):
    rig.link.deliver(0x000, bytes([0x01, NODE_ID]))
    m = mark(rig)
    rig.link.deliver(0x200 + NODE_ID, b"\x06")  # too short
    rig.link.deliver(0x200 + NODE_ID, struct.pack("<Hb", 0x06, 5))  # mode 5 unsupported
    codes = [struct.unpack_from("<H", d)[0] for d in sent(rig, 0x80 + NODE_ID, m)]
    assert codes == [0x8210, 0x6320]
    assert rig.master.sdo[0x6060].raw == 0
    assert rig.master.sdo[0x6040].raw == 0x06  # the valid part of the PDO was applied
    rig.run(ticks=1)
    assert rig.drive.sm.state == State.READY_TO_SWITCH_ON


def test_tpdo_every_nth_sync_and_event_driven_with_inhibit_and_timer(rig):
    rig.master.tpdo.read()
    t2 = rig.master.tpdo[2]
    t2.trans_type = 3
    t2.enabled = True
    t2.save()
    t4 = rig.master.tpdo[4]
    t4.clear()
    t4.add_variable(0x6041)
    t4.trans_type = 255
    t4.event_timer = 50
    t4.inhibit_time = 100  # x 100 us = 10 ms
    t4.enabled = True
    t4.save()
    rig.link.deliver(0x000, bytes([0x01, NODE_ID]))
    m = mark(rig)
    rig.run(0.3, sync_period_us=10_000)
    assert len(sent(rig, 0x280 + NODE_ID, m)) == 10  # 30 SYNCs, every 3rd
    ev = [t for t, c, d in rig.link.frames[m:] if c == 0x480 + NODE_ID]
    assert len(ev) == 6 and {b - a for a, b in itertools.pairwise(ev)} == {50_000}
    m = mark(rig)
    rig.cw(0x06)  # statusword changes: sent at once (inhibit time has passed)
    rig.cw(0x07)  # changes again within 10 ms: held back by the inhibit time
    ev2 = [(t, d) for t, c, d in rig.link.frames[m:] if c == 0x480 + NODE_ID]
    assert len(ev2) == 1
    rig.run(0.012)
    ev2 = [(t, d) for t, c, d in rig.link.frames[m:] if c == 0x480 + NODE_ID]
    assert len(ev2) == 2 and ev2[1][0] - ev2[0][0] == 10_000
    assert struct.unpack("<H", ev2[1][1])[0] & 0x6F == 0x23


def test_remap_by_the_cia301_procedure_and_use_it(rig):
    rig.master.tpdo.read()
    t1 = rig.master.tpdo[1]
    t1.clear()
    t1.add_variable(0x6041)
    t1.add_variable(0x606C)
    t1.add_variable(0x2310)
    t1.trans_type = 1
    t1.enabled = True
    t1.save()
    rig.link.deliver(0x000, bytes([0x01, NODE_ID]))
    rig.run(0.02, sync_period_us=10_000)
    assert rig.master.tpdo[1]["Statusword"].raw & 0x4F == 0x40
    assert len(sent(rig, 0x180 + NODE_ID)[-1]) == 7


def test_remap_violations_are_refused_with_the_right_abort(rig):
    a = rig.abort_code
    assert a(0x1A00, 0, 0) == 0x08000022  # mapping while the PDO is valid
    assert a(0x1A00, 1, 0x60410010) == 0x08000022
    assert a(0x1800, 1, 0x181) == 0x06090030  # other COB-ID while valid
    assert a(0x1800, 2, 252) == 0x06090030  # RTR-only transmission type
    assert a(0x1800, 3, 10) == 0x06090030  # inhibit time while valid
    rig.master.sdo[0x1800][1].raw = 0x80000183
    assert a(0x1A00, 1, 0x60410010) == 0x08000022  # sub-index 0 must be 0 first
    rig.master.sdo[0x1A00][0].raw = 0
    assert a(0x1A00, 1, 0x10000020) == 0x06040041  # 0x1000 is not mappable
    assert a(0x1A00, 1, 0x99990020) == 0x06020000
    assert a(0x1A00, 1, 0x60410020) == 0x06040043  # wrong length
    for i, entry in enumerate([0x60640020, 0x606C0020, 0x60410010], 1):
        rig.master.sdo[0x1A00][i].raw = entry
    assert a(0x1A00, 0, 3) == 0x06040042  # 80 bits > 64
    assert a(0x1A00, 0, 9) == 0x06090031
    assert rig.master.sdo[0x1A00][0].raw == 0  # refused writes left no trace
    rig.master.sdo[0x1A00][0].raw = 2
    rig.master.sdo[0x1800][1].raw = 0x183
    rig.link.deliver(0x000, bytes([0x01, NODE_ID]))
    rig.link.sync()
    assert len(sent(rig, 0x180 + NODE_ID)[-1]) == 8


def test_emcy_history_and_error_register(rig):
    m = mark(rig)
    rig.master.sdo[0x2700].raw = 0x4310  # simulated over-temperature
    rig.run(ticks=2)
    frame = sent(rig, 0x80 + NODE_ID, m)[0]
    code, reg = struct.unpack_from("<HB", frame)
    assert (code, reg) == (0x4310, 0x09)  # generic + temperature
    assert rig.master.sdo[0x1001].raw == 0x09
    assert rig.master.sdo[0x603F].raw == 0x4310
    assert rig.master.sdo[0x1003][0].raw == 1
    assert rig.master.sdo[0x1003][1].raw & 0xFFFF == 0x4310
    assert rig.drive.sm.state == State.FAULT
    rig.cw(0x80)
    assert rig.drive.sm.state == State.FAULT  # the cause persists
    rig.master.sdo[0x2700].raw = 0
    rig.cw(0x00)
    m = mark(rig)
    rig.cw(0x80)
    assert rig.drive.sm.state == State.SWITCH_ON_DISABLED
    assert sent(rig, 0x80 + NODE_ID, m) == [bytes(8)]  # "error reset / no error"
    assert rig.master.sdo[0x1001].raw == 0
    assert rig.abort_code(0x1003, 0, 1) == 0x06090030
    rig.master.sdo[0x1003][0].raw = 0
    assert rig.master.sdo[0x1003][0].raw == 0


def test_sdo_abort_codes_and_nothing_changes(rig):
    a = rig.abort_code
    with pytest.raises(canopen.SdoAbortedError) as err:
        rig.master.sdo.upload(0x1234, 0)
    assert err.value.code == 0x06020000
    with pytest.raises(canopen.SdoAbortedError) as err:
        rig.master.sdo.upload(0x1018, 9)
    assert err.value.code == 0x06090011
    assert a(0x6041, None, 0x27) == 0x06010002
    assert a(0x6060, None, 5) == 0x06090030  # unsupported mode
    assert a(0x605A, None, 9) == 0x06090031
    assert a(0x605D, None, 0) == 0x06090032
    assert a(0x2500, 3, -5.0) == 0x06090030  # W2 below W1
    rig.master.sdo[0x607D][2].raw = 10**6
    assert a(0x607D, 1, 10**9) == 0x06090036  # min above max
    rig.master.sdo[0x607D][2].raw = 2**31 - 1
    with pytest.raises(canopen.SdoAbortedError) as err:
        rig.master.sdo.download(0x6040, 0, b"\x06\x00\x00\x00")
    assert err.value.code == 0x06070010
    rig.enable()
    assert a(0x2010, 1, 5.0) == 0x08000022  # scaling is locked while enabled
    assert a(0x2300, None, 1) == 0x08000022  # segment start outside segment mode
    assert rig.master.sdo[0x6060].raw == 0
    assert rig.master.sdo[0x605A].raw == 2
    assert rig.master.sdo[0x2500][3].raw == pytest.approx(2.8)
    assert rig.master.sdo[0x2010][1].raw == 1e6
    assert rig.drive.sm.state == State.OPERATION_ENABLED


def test_segmented_sdo_outside_a_transfer_is_refused(rig):
    m = mark(rig)
    rig.link.deliver(SDO_RX, bytes([0x00, 1, 2, 3, 4, 5, 6, 7]))  # download segment, no init
    rig.link.deliver(SDO_RX, bytes([0x60, 0, 0, 0, 0, 0, 0, 0]))  # upload segment, no init
    replies = sent(rig, 0x580 + NODE_ID, m)
    assert [r[0] for r in replies] == [0x80, 0x80]
    assert [struct.unpack_from("<I", r, 4)[0] for r in replies] == [0x05040001] * 2
    rig.link.deliver(SDO_RX, bytes([0x21, 0x00, 0x21, 0, 40, 0, 0, 0]))  # to a writable DOMAIN
    assert sent(rig, 0x580 + NODE_ID, m)[-1][0] == 0x60
    rig.link.deliver(SDO_RX, bytes([0x21, 0x41, 0x60, 0, 4, 0, 0, 0]))  # to the statusword
    assert struct.unpack_from("<I", sent(rig, 0x580 + NODE_ID, m)[-1], 4)[0] == 0x06010002


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(1, 0x7FF), st.binary(max_size=8), st.booleans()),
                max_size=40))
def test_garbage_frames_do_not_stop_the_node(frames):
    rig = make_rig()
    for can_id, data, remote in frames:
        rig.link.deliver(can_id, data, remote)
        rig.run(ticks=1)
    rig.run(0.01, sync_period_us=5000)
    assert rig.master.sdo[0x1000].raw == 0x00020192


def _table(n: int) -> bytes:
    from firmware_model.segments import LocationSegment, encode_location_table

    return encode_location_table([LocationSegment((0, 0, 0, 0, 0.01 * i, 0.001 * i), 100, i)
                                  for i in range(n)])


def test_sdo_block_download_of_a_table(rig):
    table = _table(50)
    m = mark(rig)
    with rig.master.sdo.open(0x2100, 0, "wb", size=len(table), block_transfer=True) as f:
        f.write(table)
    frames = rig.link.frames[m:]
    assert rig.master.sdo[0x2101].raw == 50 and rig.master.sdo[0x2100].raw == table
    assert len(frames) <= 240  # 229 data frames, 2 acks, initiate and end with answers


def test_block_download_refusals_keep_the_old_table(rig):
    good = _table(3)
    rig.master.sdo[0x2100].raw = good
    sdo = 0x600 + NODE_ID

    def block(data: bytes, crc_ok: bool = True, announce: int | None = None) -> int:
        from canopen.sdo.base import CrcXmodem

        size = len(data) if announce is None else announce
        rig.link.deliver(sdo, bytes([0xC6, 0x00, 0x21, 0]) + struct.pack("<I", size))
        chunks = [data[i:i + 7] for i in range(0, len(data), 7)]
        for k, c in enumerate(chunks, 1):
            rig.link.deliver(sdo, bytes([k | (0x80 if k == len(chunks) else 0)])
                             + c.ljust(7, b"\0"))
        crc = CrcXmodem()
        crc.process(data)
        value = crc.final() if crc_ok else crc.final() ^ 0xFFFF
        unused = 7 - len(chunks[-1])
        rig.link.deliver(sdo, bytes([0xC1 | unused << 2]) + struct.pack("<H", value) + bytes(5))
        reply = sent(rig, 0x580 + NODE_ID)[-1]
        return struct.unpack_from("<I", reply, 4)[0] if reply[0] == 0x80 else reply[0]

    assert block(_table(5), crc_ok=False) == 0x05040004  # CRC error
    assert block(_table(5), announce=64) == 0x06070010  # not the announced size
    assert block(b"\x01" * 33) == 0x06070010  # not a whole number of records
    assert rig.master.sdo[0x2100].raw == good
    assert block(_table(5)) == 0xA1  # and a good one is taken
    assert rig.master.sdo[0x2101].raw == 5
