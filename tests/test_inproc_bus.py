"""The in-process CAN bus: a python-can plug-in with wire timing, arbitration, load and
fault injection, deterministic in virtual time."""

from __future__ import annotations

import can
import pytest

from hal_hil.can_timing import frame_bits
from hal_hil.candump import candump_line
from sim_bridge.inproc_bus import FaultRule, InProcessBus, get_channel, remove_channel


@pytest.fixture
def pair(request):
    name = f"t-{request.node.name}"
    a = can.Bus(interface="inproc", channel=name, bitrate=500_000)
    b = can.Bus(interface="inproc", channel=name)
    yield a, b, a.wire
    a.shutdown()
    b.shutdown()
    remove_channel(name)


def msg(can_id: int, data: bytes = b"") -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def test_is_a_python_can_interface_plugin(pair):
    a, b, _wire = pair
    assert isinstance(a, InProcessBus) and a.wire is b.wire
    a.send(msg(0x123, b"\x01\x02"))
    got = b.recv(0)
    assert got.arbitration_id == 0x123 and bytes(got.data) == b"\x01\x02"
    assert b.recv(0) is None  # never waits: there is no wall time to wait for
    assert a.recv(0) is None  # no echo unless receive_own_messages


def test_frames_take_their_stuffed_length_at_the_bitrate(pair):
    a, b, wire = pair
    a.send(msg(0x181, bytes(8)))
    got = b.recv(0)
    bits = frame_bits(0x181, bytes(8))
    assert wire.now_ns == bits * 2000  # 500 kbit/s: 2 us per bit
    assert got.timestamp == pytest.approx(bits * 2e-6)


def test_arbitration_lowest_identifier_wins_among_waiting_frames(pair):
    a, b, wire = pair
    order = []
    b.add_listener(lambda m: order.append(m.arbitration_id))

    def burst() -> None:  # three nodes queue frames at the same instant
        for cid in (0x281, 0x181, 0x701):
            a.send(msg(cid, b"\x00"))
        a.send(msg(0x080))

    wire.call_at(1_000_000, burst)
    wire.run_until(10_000_000)
    assert order == [0x080, 0x181, 0x281, 0x701]


def test_bus_load_and_a_full_transmit_queue(pair):
    a, _b, wire = pair
    cancel = wire.call_every(1_000_000, lambda: a.send(msg(0x100, bytes(8))))
    wire.run_for(0.1)
    expected = frame_bits(0x100, bytes(8)) * 2e-6 / 1e-3
    assert wire.bus_load() == pytest.approx(expected, rel=0.02)
    cancel()
    wire.flush()
    a.tx_queue_len = 2
    wire._flushing = True  # as inside a timer: frames wait for the wire
    a.send(msg(0x100))
    a.send(msg(0x100))
    with pytest.raises(can.CanOperationError, match="transmit buffer full"):
        a.send(msg(0x100))
    wire._flushing = False
    wire.flush()


def test_fault_injection_drop_delay_corrupt(pair):
    a, b, wire = pair
    wire.faults.append(FaultRule("drop", can_id=0x201, count=1))
    wire.faults.append(FaultRule("corrupt", can_id=0x202, xor=b"\x0f"))
    wire.faults.append(FaultRule("delay", can_id=0x203, delay_ns=5_000_000))
    for cid in (0x201, 0x201, 0x202):
        a.send(msg(cid, b"\x11\x22"))
    got = [(m.arbitration_id, bytes(m.data)) for m in iter(lambda: b.recv(0), None)]
    assert got == [(0x201, b"\x11\x22"), (0x202, b"\x1e\x2d")]  # first 0x201 lost
    assert wire.frames_dropped == 1
    t0 = wire.now_ns
    a.send(msg(0x203, b"\x01"))
    m = b.recv(0)
    assert m.timestamp * 1e9 >= t0 + 5_000_000


def test_same_script_same_timestamps():
    def script(name: str) -> list[str]:
        a = InProcessBus(name)
        b = InProcessBus(name)
        lines: list[str] = []
        a.wire.monitors.append(lambda m: lines.append(candump_line(m)))
        a.wire.call_every(1_000_000, lambda: a.send(msg(0x80)))
        b.add_listener(lambda m: b.send(msg(0x181, b"\x27\x06")))
        a.wire.run_for(0.01)
        remove_channel(name)
        return lines

    first, second = script("d1"), script("d2")
    assert first == second and len(first) == 18  # the 10th SYNC ends after 10 ms
    end_us = 1000 + frame_bits(0x080, b"")  # 1 Mbit/s: 1 us per bit
    assert first[0] == f"(0000000000.{end_us:06d}) vcan0 080#"


def test_get_channel_validates_bitrate():
    with pytest.raises(ValueError):
        get_channel("bad-rate", bitrate=0)


def test_a_send_returns_with_its_answer_while_a_background_generator_saturates_the_bus(request):
    """A traffic generator that keeps its transmit queue full (cangen at the bus's limit):
    a send from outside the callbacks returns once its frame and the answer to it are through,
    instead of running the wire for good (the soak's hang)."""
    name = f"t-{request.node.name}"
    host = can.Bus(interface="inproc", channel=name)
    node = can.Bus(interface="inproc", channel=name)
    gen = can.Bus(interface="inproc", channel=name, background=True, tx_queue_len=8)
    wire = host.wire
    answers: list[can.Message] = []
    node.add_listener(lambda m: node.send(msg(0x581, m.data)) if m.arbitration_id == 0x601
                      else None)
    host.add_listener(lambda m: answers.append(m) if m.arbitration_id == 0x581 else None)
    gen.add_listener(lambda m: None)
    fill = [0]

    def flood() -> None:  # every 50 us, as many 0x7E0 frames as its queue takes
        while gen.tx_pending < gen.tx_queue_len:
            fill[0] += 1
            gen.send(msg(0x7E0, bytes(8)))

    wire.call_every(50_000, flood)
    wire.run_for(0.01)
    assert wire.bus_load() > 0.95
    t0 = wire.now
    host.send(msg(0x601, bytes([0x40, 0, 0x10, 0, 0, 0, 0, 0])))
    assert [m.data[0] for m in answers] == [0x40]  # the answer came within the send
    assert wire.now - t0 < 0.001  # higher priority than the flood: within a few frames
    assert wire._pending  # the generator's frames still wait: not run until idle
    for b in (host, node, gen):
        b.shutdown()
    assert wire._background == 0
    remove_channel(name)
