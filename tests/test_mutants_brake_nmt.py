"""The brake's timing and the NMT slave and heartbeat consumer exactly (CiA 301 7.2.8): written
against the survivors of a mutation run over firmware_model/brake.py and nmt.py
(bench/mutation.py)."""

from __future__ import annotations

from firmware_model.brake import Brake, BrakeState
from firmware_model.nmt import (
    NMT_PRE_OPERATIONAL,
    NMT_RESET_COMMUNICATION,
    NMT_RESET_NODE,
    NMT_START,
    NMT_STOP,
    HeartbeatConsumer,
    NmtSlaveState,
    NmtState,
)


def test_the_default_brake_opens_in_40_ms_and_closes_in_30():
    b = Brake()
    assert (b.release_delay_us, b.engage_delay_us, b.state) == (40_000, 30_000,
                                                                BrakeState.ENGAGED)
    b.command(True)
    b.advance(39_999)
    assert b.state is BrakeState.RELEASING and b.engaged_command is False
    b.advance(1)
    assert b.is_open
    b.command(False)
    b.advance(29_999)
    assert b.state is BrakeState.ENGAGING and b.engaged_command is True
    b.advance(1)
    assert b.is_closed


def test_a_brake_without_delay_switches_at_once_and_one_of_1_us_after_1_us():
    b = Brake(0, 0)
    b.command(True)
    assert b.is_open
    b.command(False)
    assert b.is_closed
    b = Brake(1, 1)
    b.command(True)
    assert b.state is BrakeState.RELEASING
    b.advance(1)
    assert b.is_open


def test_nmt_states_and_commands():
    n = NmtSlaveState()
    assert n.state is NmtState.INITIALISING
    assert n.command(NMT_START) is None and n.state is NmtState.INITIALISING  # not yet booted
    n.booted()
    assert n.state is NmtState.PRE_OPERATIONAL
    for cs, state in ((NMT_START, NmtState.OPERATIONAL), (NMT_STOP, NmtState.STOPPED),
                      (NMT_PRE_OPERATIONAL, NmtState.PRE_OPERATIONAL),
                      (NMT_STOP, NmtState.STOPPED), (0x55, NmtState.STOPPED)):
        assert n.command(cs) is None
        assert n.state is state
    for cs in (NMT_RESET_NODE, NMT_RESET_COMMUNICATION):
        n.booted()
        assert n.command(cs) == cs and n.state is NmtState.INITIALISING


def test_heartbeat_consumer_watches_only_configured_producers_from_their_first_beat():
    c = HeartbeatConsumer()
    assert c.times_us == {} and c.expired(10**9) == []
    c.configure([(5 << 16) | 100, (0 << 16) | 50, (7 << 16) | 0, (9 << 16) | 200])
    assert c.times_us == {5: 100_000, 9: 200_000}  # node 0 or time 0: unused entries
    assert c.heard(7, 0) is False and 7 not in c.last_seen_us  # not watched
    assert c.heard(5, 1_000) is False and c.heard(9, 1_000) is False
    assert c.expired(101_000) == []  # exactly its time: not yet late
    assert c.expired(101_001) == [5]
    assert c.expired(500_000) == [9]  # and 5 is not reported twice
    assert c.lost == {5, 9}
    assert c.heard(5, 600_000) is True and c.lost == {9}  # heard again: back, said once
    assert c.heard(5, 650_000) is False
    c.configure([(9 << 16) | 200])  # 5 no longer watched: forgotten
    assert set(c.last_seen_us) == {9} and c.expired(10**9) == []
