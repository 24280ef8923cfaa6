"""The fault campaign (issue 10, scope 1): every fault of sim_bridge.fault_campaign on a move in
CSP and in segment mode. For each: the host neither raises nor hangs, the run ends the way the
fault's ``expect`` says (completed, or the cause named), every brake is closed, no joint moves
while its brake is closed (the arm does not fall), and the candump log shows the sequence: each
drive's power stage off on the wire (a statusword in a TPDO or an SDO answer, or its boot-up)."""

from __future__ import annotations

import re
import struct

import can
import pytest

from hal_hil import cia402
from sim_bridge.fault_campaign import AFTER_S, DRIFT_LIMIT, FAULT_AT_S, FAULTS, SETTLE_S, run_case

OFF = (cia402.State.SWITCH_ON_DISABLED, cia402.State.FAULT)


def last_words(frames: list[can.Message], after: float) -> dict[int, str]:
    """Per node, the last thing the wire says about its power stage after ``after``: the CiA
    402 state of its last statusword (TPDO1 or an SDO upload of 0x6041), or 'boot-up'."""
    out: dict[int, str] = {}
    for m in frames:
        if m.timestamp < after:
            continue
        cid, d = m.arbitration_id, bytes(m.data)
        if 0x181 <= cid <= 0x186 and len(d) >= 2:
            out[cid - 0x180] = cia402.state_of(struct.unpack_from("<H", d)[0]).name
        elif 0x581 <= cid <= 0x586 and d[:4] == b"\x4b\x41\x60\x00":
            out[cid - 0x580] = cia402.state_of(struct.unpack_from("<H", d, 4)[0]).name
        elif 0x701 <= cid <= 0x706 and d == b"\x00":
            out[cid - 0x700] = "boot-up"
    return out


@pytest.mark.parametrize("mode", ["csp", "segments"])
@pytest.mark.parametrize("fault", FAULTS, ids=[f.name for f in FAULTS])
def test_fault(tmp_path, fault, mode):
    log = tmp_path / "candump.log"
    o = run_case(fault, mode, candump=log)
    assert o.host_error is None, o.host_error
    assert o.sim_s < FAULT_AT_S + 1.6 + AFTER_S + SETTLE_S + 3.0, "the host hung"
    assert re.search(fault.expect, o.verdict_text), (o.verdict_text, o.row())
    assert o.brakes_closed and o.braked_periods is not None, o.row()
    assert max(o.drift.values()) < DRIFT_LIMIT, o.drift  # nothing moved with its brake closed
    assert set(o.drive_states.values()) <= {"Switch on disabled", "Fault", "off"}, o.row()
    assert not o.unconfirmed, o.unconfirmed
    frames = list(can.CanutilsLogReader(str(log)))
    assert frames and frames[-1].timestamp >= o.t_fault_s + SETTLE_S
    words = last_words(frames, o.t_fault_s)
    if fault.name == "host_dies":  # the drives stop by themselves: SYNC lost, then heartbeat
        host = [m for m in frames if m.timestamp > o.t_fault_s
                and m.arbitration_id in (0x080, 0x77F, *range(0x201, 0x207))]
        assert not host
        assert all(codes[:2] == ["0xFF10", "0x8130"] for codes in o.emcy.values()), o.emcy
    else:
        for node in range(1, 7):
            assert words.get(node) in {"SWITCH_ON_DISABLED", "FAULT", "boot-up"}, (node, words)
    if fault.name == "heartbeat_lost":
        assert not [m for m in frames if m.arbitration_id == 0x704 and m.timestamp > o.t_fault_s]
    if fault.name == "power_loss":  # its brake closed at once: the shoulder held the boom
        assert words[2] in {"boot-up", "SWITCH_ON_DISABLED"}
        assert o.travel["j2_shoulder"] < 0.005, o.travel
    if fault.name in ("sync_lost_3", "sync_lost", "stuck_fault", "emcy_storm"):
        assert o.detected_periods is not None and o.detected_periods <= 3, o.row()
