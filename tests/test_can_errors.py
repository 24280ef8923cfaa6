"""CAN error states (issue 10, scope 2): ISO 11898-1 fault confinement per controller, error
frames, retransmission, bus-off and its recovery on the in-process bus, the drive's CiA 301 /
CiA 402 reaction, and the whole system's on the embedded rack (one drive driven into bus-off;
a 50 ms burst of bus errors during a move)."""

from __future__ import annotations

import re
import struct

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_model.cia402 import State
from hal_hil.can_timing import frame_bits
from hal_hil.candump import candump_line
from hal_hil.embedded import EmbeddedRobot
from hal_hil.motion import ERROR, MotionRuntime, go_from_here
from hal_hil.testing import CandumpLog
from sim_bridge import can_errors as ce
from sim_bridge.can_errors import FaultConfinement
from sim_bridge.inproc_bus import FaultRule, InProcessBus, remove_channel

ACTIVE, PASSIVE, BUS_OFF = can.BusState.ACTIVE, can.BusState.PASSIVE, can.BusState.ERROR


# ---- the counter model ------------------------------------------------------------------------
EVENTS = st.lists(st.one_of(
    st.sampled_from(["tx_error", "rx_error", "tx_ok", "rx_ok"]),
    st.integers(min_value=1, max_value=200)), max_size=400)


def apply(c: FaultConfinement, event: str | int) -> can.BusState | None:
    if isinstance(event, int):
        return c.recessive_runs(event)
    return {"tx_error": c.transmit_error, "rx_error": c.receive_error,
            "tx_ok": c.transmit_ok, "rx_ok": c.receive_ok}[event]()


@settings(max_examples=300, deadline=None)
@given(EVENTS)
def test_counters_stay_in_range_and_the_state_is_a_function_of_them(events):
    c = FaultConfinement()
    for e in events:
        before = (c.tec, c.rec, c.state)
        changed = apply(c, e)
        assert c.tec >= 0 and 0 <= c.rec <= ce.REC_MAX
        assert c.state is ce.state_of(c.tec, c.rec)
        assert changed is (c.state if c.state is not before[2] else None)
        if before[2] is BUS_OFF and not isinstance(e, int):
            assert (c.tec, c.rec) == before[:2]  # off the bus: only recessive bits count
        if e == "rx_ok" and before[1] > 127 and before[2] is not BUS_OFF:
            assert 119 <= c.rec <= 127
        if e == "tx_error" and before[2] is not BUS_OFF:
            assert c.tec == before[0] + 8


@settings(max_examples=100, deadline=None)
@given(st.integers(min_value=0, max_value=2000))
def test_rec_saturates_and_one_good_frame_brings_it_back_below_128(errors):
    c = FaultConfinement()
    for _ in range(errors):
        c.receive_error()
    assert c.rec == min(errors, 255) and c.tec == 0
    assert c.state is (PASSIVE if errors > 127 else ACTIVE)  # a receiver never goes bus-off
    c.receive_ok()
    assert c.rec == (119 if errors > 127 else max(0, errors - 1))
    assert c.state is ACTIVE


def test_transmit_errors_passive_at_16_bus_off_at_32_recovered_after_128_runs():
    c = FaultConfinement()
    states = [apply(c, "tx_error") for _ in range(32)]
    assert states[15] is PASSIVE and states[31] is BUS_OFF
    assert [s for s in states if s] == [PASSIVE, BUS_OFF] and c.tec == 256
    assert c.recessive_runs(127) is None and c.runs_to_recovery() == 1
    assert c.recessive_runs(1) is ACTIVE and (c.tec, c.rec) == (0, 0)
    c.tec = 130
    assert c.transmit_ok() is None and c.transmit_ok() is None and c.transmit_ok() is ACTIVE


def test_error_frame_contents_follow_linux_can_error_h():
    c = FaultConfinement()
    c.transmit_error()
    assert ce.bus_error_frame(c, True, True, None) == (0x2A8, bytes.fromhex("0000801900000800"))
    r = FaultConfinement()
    r.receive_error()
    assert ce.bus_error_frame(r, False, True, None) == (0x288, bytes.fromhex("0000000800000001"))
    assert ce.bus_error_frame(r, False, False, None) == (0x288, bytes.fromhex("0000040000000001"))
    c.tec = 128
    assert ce.bus_error_frame(c, True, False, PASSIVE) == (0x28C, bytes.fromhex("0020810000008000"))
    c.tec = 264
    assert ce.bus_error_frame(c, True, True, BUS_OFF)[0] == 0x2E8  # CAN_ERR_BUSOFF, TEC as 255
    assert ce.bus_error_frame(c, True, True, BUS_OFF)[1][6] == 255
    assert ce.controller_status(0, 200) == 0x10 and ce.controller_status(200, 200) == 0x30
    assert ce.state_frame(c, restarted=True) == (0x100, bytes(8))
    c.tec = 0
    assert ce.state_frame(c) == (0x204, bytes.fromhex("0040000000000000"))


# ---- the wire ---------------------------------------------------------------------------------
@pytest.fixture
def trio(request):
    """Three controllers on one 1 Mbit/s wire (one bit = 1 us)."""
    name = f"e-{request.node.name}"
    buses = [InProcessBus(name) for _ in range(3)]
    yield (*buses, buses[0].wire)
    for b in buses:
        b.shutdown()
    remove_channel(name)


def msg(can_id: int, data: bytes = b"") -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def received(bus: InProcessBus) -> list[can.Message]:
    return list(iter(lambda: bus.recv(0), None))


def test_an_error_costs_an_error_frame_and_the_frame_is_sent_again(trio):
    a, b, c, wire = trio
    lines: list[str] = []
    wire.monitors.append(lambda m: lines.append(candump_line(m)))
    wire.faults.append(FaultRule("error", can_id=0x181, count=1))
    a.send(msg(0x181, bytes(range(8))))
    fb = frame_bits(0x181, bytes(range(8)))
    err, frame = received(b)
    assert err.is_error_frame and err.arbitration_id == 0x288 and err.dlc == 8
    assert bytes(err.data) == bytes.fromhex("0000000800000001")  # CRC error, REC 1
    assert err.timestamp == pytest.approx((fb + 7) * 1e-6)  # to the ACK slot, 7+8+3 bits
    assert not frame.is_error_frame and bytes(frame.data) == bytes(range(8))
    assert frame.timestamp == pytest.approx((2 * fb + 7) * 1e-6)
    (own,) = received(a)  # the transmitter's report: no ACK, on transmission, TEC 8
    assert own.arbitration_id == 0x2A8 and bytes(own.data) == bytes.fromhex("0000801900000800")
    assert lines[0] == f"(0000000000.{fb + 7:06d}) vcan0 200002A8#0000801900000800"
    assert lines[1].endswith(" 181#0001020304050607")
    assert (a.controllers[None].tec, b.controllers[None].rec, c.controllers[None].rec) \
        == (7, 0, 0)
    assert wire.frames_errored == 1 and wire.frames_delivered == 1


def test_a_stuff_error_after_n_bits_holds_the_wire_for_n_plus_17_bits(trio):
    a, b, _c, wire = trio
    wire.faults.append(FaultRule("error", count=1, after_bits=20))
    a.send(msg(0x123, b"\x55"))
    err, frame = received(b)
    assert err.timestamp == pytest.approx(37e-6) and bytes(err.data)[2] == ce.CAN_ERR_PROT_STUFF
    assert frame.timestamp == pytest.approx((37 + frame_bits(0x123, b"\x55")) * 1e-6)


def test_bus_off_after_32_errors_and_back_after_128_x_11_idle_bits(trio):
    a, b, c, wire = trio
    states = []
    a.on_controller_state = lambda key, s: states.append((wire.now_ns // 1000, s))
    wire.faults.append(FaultRule("error", can_id=0x181, count=10**6))
    a.send(msg(0x181, b"\x01\x02"))
    fb = frame_bits(0x181, b"\x01\x02")
    # 16 attempts back to back, then error passive: 8 bits of suspend transmission before each
    t_passive = 16 * (fb + 7)
    t_off = 32 * (fb + 7) + 16 * 8
    assert states == [(t_passive, PASSIVE), (t_off, BUS_OFF)]
    assert a.state is BUS_OFF and wire.frames_errored == 32 and wire.frames_aborted == 1
    errors = received(b)
    assert len(errors) == 32 and all(m.is_error_frame for m in errors)  # the frame never came
    assert errors[-1].arbitration_id == 0x288 and errors[-1].data[7] == 32
    a.send(msg(0x182, b"\x07"))  # bus-off: it waits in the controller's queue
    c.send(msg(0x300, b"\x08"))  # and the controller hears nothing
    assert [m.arbitration_id for m in received(b)] == [0x300]
    t_c = t_off + frame_bits(0x300, b"\x08")
    assert not [m for m in received(a) if not m.is_error_frame]
    wire.run_for(0.01)
    # recovery: the bus-off error frame's end and c's frame count one run of 11 recessive bits
    # each, the idle bus one per 11 bit times
    t_back = t_c + 126 * 11
    assert states[-1] == (t_back, ACTIVE) and (a.controllers[None].tec, a.state) == (0, ACTIVE)
    (late,) = received(b)
    assert late.arbitration_id == 0x182
    assert late.timestamp == pytest.approx((t_back + frame_bits(0x182, b"\x07")) * 1e-6)
    restarted = [m for m in received(a) if m.is_error_frame]
    assert [(m.arbitration_id, bytes(m.data)) for m in restarted] == [(0x100, bytes(8))]


def test_on_a_busy_bus_each_frame_is_one_run_of_recessive_bits(trio):
    a, b, c, wire = trio
    back = []
    a.on_controller_state = lambda key, s: back.append(wire.now_ns) if s is ACTIVE else None
    wire.faults.append(FaultRule("error", sender=a.controllers[None], count=32))
    a.send(msg(0x181))
    assert a.state is BUS_OFF
    c.tx_queue_len = 500
    ends = []
    b.add_listener(lambda m: ends.append(wire.now_ns))
    for _ in range(200):  # back to back: no idle bus between them
        c.send(msg(0x300, bytes(8)))
    assert back == [ends[126]]  # the error frame's end and 127 frames: 128 runs


def test_a_burst_hits_every_frame_on_the_wire_in_its_window(trio):
    a, b, _c, wire = trio
    wire.faults.append(FaultRule.burst(1_000_000, 500_000))
    wire.call_at(950_000, lambda: a.send(msg(0x181, bytes(8))))  # on the wire at 1 ms
    wire.run_until(3_000_000)
    fb = frame_bits(0x181, bytes(8))
    got = received(b)
    errors = [m for m in got if m.is_error_frame]
    starts = [950 + k * (fb + 7) for k in range(len(errors) + 1)]
    assert all(s < 1500 for s in starts[:-1]) and starts[-1] >= 1500
    assert got[-1].arbitration_id == 0x181
    assert got[-1].timestamp == pytest.approx((starts[-1] + fb) * 1e-6)
    assert a.controllers[None].tec == 8 * len(errors) - 1 and len(errors) == 5


def test_errors_count_against_the_sending_controller_of_a_shared_connection(trio):
    a, b, _c, wire = trio
    a.use_controllers([1, 2])
    wire.faults.append(FaultRule("error", sender=2, count=1))
    a.send_from(1, msg(0x181))
    a.send_from(2, msg(0x182))
    assert (a.controllers[1].tec, a.controllers[2].tec) == (0, 7)
    assert a.controllers[1].rec == 0 and b.controllers[None].rec == 0  # 1 up, 1 down
    assert wire.frames_errored == 1
    with pytest.raises(can.CanOperationError, match="send_from"):
        a.send(msg(0x183))


def test_runs_with_errors_are_deterministic():
    def script(name: str) -> list[str]:
        buses = [InProcessBus(name) for _ in range(3)]
        wire = buses[0].wire
        lines: list[str] = []
        wire.monitors.append(lambda m: lines.append(candump_line(m)))
        wire.faults.append(FaultRule.burst(2_000_000, 3_000_000))
        wire.faults.append(FaultRule("error", sender=buses[2].controllers[None], count=40))
        for i, b in enumerate(buses):
            wire.call_every(1_000_000, lambda b=b, i=i: b.send(msg(0x181 + i, bytes(i + 2))))
        wire.run_for(0.02)
        for b in buses:
            b.shutdown()
        remove_channel(name)
        return lines

    first = script("det-1")
    assert first == script("det-2") and any(" 200002" in x for x in first)


# ---- the drive's reaction ----------------------------------------------------------------------
# (the node's reaction to each error state, per 0x6007 and with its EMCYs, is driven directly in
# tests/test_mutants_node_power_and_can.py)


# ---- the system: one drive into bus-off ----------------------------------------------------------
LINE = re.compile(r"^\((\d{10}\.\d{6})\) vcan0 ([0-9A-F]{3}|[0-9A-F]{8})#([0-9A-F]*)$")


def parse(path) -> list[tuple[float, int, str, bytes]]:
    out = []
    for text in path.read_text().splitlines():
        m = LINE.match(text)
        assert m, text  # every line in can-utils' exact form
        out.append((float(m[1]), int(m[2], 16), m[2], bytes.fromhex(m[3])))
    return out


def test_one_drive_driven_into_bus_off_and_back(tmp_path):
    path = tmp_path / "bus.log"
    with EmbeddedRobot(candump=path) as robot:
        m, clock, wire = robot.master, robot.clock, robot.arm.wire
        m.boot()
        m.start_sync()
        clock.sleep(0.05)
        node = robot.arm.nodes[2]
        for cw in (0x06, 0x07, 0x0F):  # node 3 (the boom) enabled in CSP, holding position
            m.controlword(3, cw)
            clock.sleep(0.02)
        clock.sleep(0.3)
        assert node.drive.sm.state == State.OPERATION_ENABLED and node.drive.brake.is_open
        rack_bus = robot.arm.rack_bus
        seen: list[tuple[float, can.BusState, State]] = []
        report = rack_bus.on_controller_state

        def spy(key, state):
            if key == 3:
                seen.append((wire.now_ns * 1e-9, state, node.drive.sm.state))
            report(key, state)

        rack_bus.on_controller_state = spy
        # 20 of its frames hit: TEC 160, error passive (at the 16th)
        wire.faults.append(FaultRule("error", sender=3, count=20))
        clock.sleep(0.1)
        assert rack_bus.controller_state(3) is PASSIVE and node.drive.brake.is_open
        # then its transceiver fails for 400 ms: every frame it sends is hit
        t0 = wire.now_ns
        wire.faults.append(FaultRule.burst(t0, 400_000_000, sender=3))
        clock.sleep(0.39)
        assert m.joints[3].lost  # the host's heartbeat consumer: 0x703 silent for > 350 ms
        boom = robot.arm.plant.ports[2].position()
        clock.sleep(0.5)
        assert abs(robot.arm.plant.ports[2].position() - boom) < 1e-3  # the brake holds
        assert rack_bus.controller_state(3) is not BUS_OFF and not m.joints[3].lost
        assert 0x8140 in m.joints[3].emcy_log
        assert node.drive.sm.state == State.FAULT and node.drive.error_code == 0x8140
        assert node.drive.brake.is_closed and 0x8140 in node.emcy.history
        assert all(rack_bus.controllers[k].tec == 0 for k in (1, 2, 4, 5, 6))
    frames = parse(path)
    errors = [(t, d) for t, cid, ident, d in frames if len(ident) == 8]
    assert all(cid & ce.CAN_ERR_FLAG for _, cid, ident, _ in frames if len(ident) == 8)
    # phase 1: node 3's TEC in the transmitter's reports, 8 up per error
    assert [d[6] for _, d in errors[:16]] == [8 * k for k in range(1, 17)]
    passive = next(t for t, cid, _, d in frames if cid == 0x2000028C or cid == 0x200002AC)
    emcy = [(t, struct.unpack_from("<HB", d)) for t, cid, _, d in frames if cid == 0x083]
    assert emcy[0][1] == (0x8120, 0x11) and emcy[0][0] > passive  # the EMCY once passive
    # phase 2: bus-off (while in Operation enabled), the 0x6007 fault reaction, cycles of
    # recovery and bus-off while the fault lasts, then back
    offs = [t for t, s, _ in seen if s is BUS_OFF]
    assert seen[0][1] is PASSIVE and seen[1][1] is BUS_OFF
    assert seen[1][2] == State.OPERATION_ENABLED and seen[2][2] != State.OPERATION_ENABLED
    assert len(offs) > 10 and seen[-1][1] is ACTIVE
    assert any(cid == 0x200002E8 for _, cid, _, _ in frames)  # CAN_ERR_BUSOFF, TEC 255
    back = seen[-1][0]
    heartbeats = [t for t, cid, _, _ in frames if cid == 0x703]
    assert not [t for t in heartbeats if offs[0] < t < back]  # silent while bus-off
    assert [t for t in heartbeats if t > back]  # and back after the recovery
    after = [code for t, (code, _) in emcy if t > back]
    assert after == [0x8140]  # recovered from bus-off (nothing stale: what it sent while
    assert robot.arm.rack.bus_off_discarded > 0  # bus-off, its CAN driver discarded)
    log = CandumpLog(path)
    assert log.of("other") and all(e.fields.get("error_frame") for e in log.of("other"))
    assert 0x8140 in [e.fields["code"] for e in log.of("emcy", 3)]


def test_a_node_in_bus_off_hears_nothing():
    with EmbeddedRobot() as robot:
        m = robot.master
        m.boot()
        m.start_sync()
        robot.clock.sleep(0.05)
        rack_bus = robot.arm.rack_bus
        report = rack_bus.on_controller_state

        def spy(key, state):
            report(key, state)
            if key == 3 and state is BUS_OFF:
                m.nmt(0x02)  # NMT stop, all nodes: on the wire while node 3 is bus-off

        rack_bus.on_controller_state = spy
        robot.arm.wire.faults.append(FaultRule("error", sender=3, count=32))
        robot.clock.sleep(0.1)
        assert rack_bus.controller_state(3) is ACTIVE  # recovered, and heard nothing meanwhile
        states = {n.id: n.nmt.state.name for n in robot.arm.nodes}
        assert states == {1: "STOPPED", 2: "STOPPED", 3: "OPERATIONAL", 4: "STOPPED",
                          5: "STOPPED", 6: "STOPPED"}


# ---- the system: a 50 ms burst of bus errors during a move ------------------------------------
def test_a_50_ms_burst_of_bus_errors_during_a_move(tmp_path):
    offsets = [np.array([0.3, 0.2, 0.1, 0.4, -0.3, 0.5]),
               np.array([0.6, 0.4, 0.25, 0.8, -0.6, 1.0])]
    with EmbeddedRobot(candump=tmp_path / "bus.log") as robot:
        rt = MotionRuntime.running(robot.master)
        go = go_from_here(rt.positions(), offsets, 800)
        device = rt.start_move(rt.prepare_move(go), 0b111111)
        robot.clock.sleep(0.3)
        wire, rack_bus, host_bus = robot.arm.wire, robot.arm.rack_bus, robot.arm.host_bus
        went: dict[object, set[can.BusState]] = {}
        rack_report = rack_bus.on_controller_state
        rack_bus.on_controller_state = lambda k, s: (went.setdefault(k, set()).add(s),
                                                     rack_report(k, s))
        host_bus.on_controller_state = lambda k, s: went.setdefault("host", set()).add(s)
        t0 = wire.now_ns
        delivered = wire.frames_delivered
        wire.faults.append(FaultRule.burst(t0, 50_000_000))
        wire.run_until(t0 + 50_000_000)
        # nothing got through; every transmitter went bus-off (the host's SYNC first), every
        # controller error passive; the outcome at the burst's end, this run's:
        assert wire.frames_delivered == delivered and wire.frames_errored > 300
        states = {k: rack_bus.controller_state(k) for k in range(1, 7)}
        assert states == {1: BUS_OFF, 2: PASSIVE, 3: ACTIVE, 4: BUS_OFF, 5: PASSIVE,
                          6: PASSIVE}
        assert host_bus.state is BUS_OFF
        assert all(PASSIVE in s for s in went.values()) and len(went) == 7
        assert {k for k, s in went.items() if BUS_OFF in s} == {"host", 1, 2, 3, 4}
        robot.clock.sleep(0.01)  # recovered within 10 ms of the burst's end
        assert host_bus.state is not BUS_OFF
        assert all(rack_bus.controller_state(k) is not BUS_OFF for k in range(1, 7))
        # no SYNC for 50 ms: every drive's SYNC monitor (0x1006) faulted it
        assert {n.drive.error_code for n in robot.arm.nodes} == {0xFF10}
        rt.wait(device, 3.0)  # the host neither hangs nor raises: the device ends in ERROR
        assert any(s & ERROR for s in device.status().values())
        robot.clock.sleep(0.5)
        assert all(n.drive.brake.is_closed for n in robot.arm.nodes)
        assert all(n.drive.sm.state == State.FAULT for n in robot.arm.nodes)
