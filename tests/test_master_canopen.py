"""The canopen library's own master (RemoteNode + BaseNode402) drives the simulated drive in
real time on python-can's virtual bus, over SDO and over PDO, each command sent once."""

from __future__ import annotations

import itertools
import struct
import time

import can
import canopen
import pytest

from firmware_model import DEFAULT_EDS, ServoNode
from sim_bridge.realtime import RealTimeRunner
from sim_bridge.rigid_joint import RigidJoint

pytestmark = pytest.mark.realtime
NODE_ID = 5
_channels = itertools.count()


class Session:
    def __init__(self) -> None:
        self.channel = f"hal-hil-test-{next(_channels)}"
        self.joint = RigidJoint(gravity_torque=4.0)
        self.node = ServoNode(NODE_ID, self.joint)
        self.drive_bus = can.Bus(interface="virtual", channel=self.channel)
        self.spy_bus = can.Bus(interface="virtual", channel=self.channel)
        self.capture = can.BufferedReader()
        self.notifier = can.Notifier(self.spy_bus, [self.capture])
        self.runner = RealTimeRunner(self.drive_bus, [self.node], self.joint.step).start()
        self.network = canopen.Network()
        self.network.connect(interface="virtual", channel=self.channel)
        self.master = canopen.BaseNode402(NODE_ID, str(DEFAULT_EDS))
        self.network.add_node(self.master)
        # wall clock on a shared 2-core machine: the drive's thread can be starved for longer
        # than canopen's defaults (a CI run failed so, and runs beside a second CI run failed
        # 3 of 3); answers and states still have to come, and each command is still sent once
        self.master.sdo.RESPONSE_TIMEOUT = 2.0
        self.master.TIMEOUT_SWITCH_STATE_SINGLE = 2.0  # (canopen: 0.4 s, 0.8 s, 0.5 s, 0.2 s)
        self.master.TIMEOUT_SWITCH_STATE_FINAL = 4.0
        self.master.TIMEOUT_SWITCH_OP_MODE = 2.0
        self.master.TIMEOUT_CHECK_TPDO = 1.0
        self.master.nmt.send_command(0x81)  # reset node; a careful master waits for boot-up
        self.master.nmt.wait_for_bootup(2.0)

    def frames(self) -> list[can.Message]:
        out = []
        while (msg := self.capture.get_message(0)) is not None:
            out.append(msg)
        return out

    def close(self) -> None:
        self.network.sync.stop()
        self.network.disconnect()
        self.notifier.stop()
        self.runner.stop()
        self.drive_bus.shutdown()
        self.spy_bus.shutdown()


@pytest.fixture
def session():
    s = Session()
    yield s
    s.close()


def controlwords(frames: list[can.Message], sdo: bool) -> list[int]:
    """Controlwords the master sent, by RPDO1 or by SDO download to 0x6040."""
    out = []
    for f in frames:
        d = bytes(f.data)
        if not sdo and f.arbitration_id == 0x200 + NODE_ID:
            out.append(struct.unpack_from("<H", d)[0])
        if sdo and f.arbitration_id == 0x600 + NODE_ID and d[0] & 0xE0 == 0x20 \
                and d[1:3] == b"\x40\x60":
            out.append(struct.unpack_from("<H", d, 4)[0])
    return out


def test_base_node_402_over_pdo(session):
    m = session.master
    m.setup_402_state_machine()  # reads the PDO configuration by SDO
    assert 0x6040 in m.rpdo_pointers and 0x6041 in m.tpdo_values
    m.nmt.state = "OPERATIONAL"
    session.network.sync.start(0.01)
    m.check_statusword()
    assert m.state == "SWITCH ON DISABLED"  # left Not ready to switch on by itself
    m.state = "OPERATION ENABLED"
    assert m.state == "OPERATION ENABLED"
    m.op_mode = "PROFILED POSITION"
    assert m.op_mode == "PROFILED POSITION"
    m.op_mode = "CYCLIC SYNCHRONOUS POSITION"
    assert m.op_mode == "CYCLIC SYNCHRONOUS POSITION"
    m.state = "QUICK STOP ACTIVE"
    assert m.state == "QUICK STOP ACTIVE"
    deadline = time.monotonic() + 2.0  # quick stop code 2: automatic transition 12
    while m.state != "SWITCH ON DISABLED" and time.monotonic() < deadline:
        m.check_statusword()
    assert m.state == "SWITCH ON DISABLED"
    m.state = "OPERATION ENABLED"
    m.sdo[0x2700].raw = 0x5530  # simulated hardware fault
    deadline = time.monotonic() + 2.0
    while not m.is_faulted() and time.monotonic() < deadline:
        m.check_statusword()
    assert m.state == "FAULT"
    m.sdo[0x2700].raw = 0
    m.reset_from_fault()
    assert m.state == "OPERATION ENABLED"
    cws = controlwords(session.frames(), sdo=False)
    # One frame per command: no command repeated because the drive was slow to answer.
    assert cws == [0x06, 0x07, 0x0F, 0x0F, 0x0F, 0x02, 0x06, 0x07, 0x0F, 0x00, 0x80,
                   0x06, 0x07, 0x0F]


def test_base_node_402_over_sdo(session):
    m = session.master
    m.tpdo.read()
    m.rpdo.read()
    for pdo in (m.rpdo[1], m.tpdo[1]):  # a master that uses no PDO at all
        pdo.enabled = False
        pdo.save()
    m.setup_402_state_machine()
    assert 0x6040 not in m.rpdo_pointers and 0x6041 not in m.tpdo_values
    m.nmt.state = "OPERATIONAL"
    m.state = "OPERATION ENABLED"
    assert m.state == "OPERATION ENABLED"
    m.op_mode = "PROFILED POSITION"
    assert m.op_mode == "PROFILED POSITION"
    m.state = "SWITCHED ON"  # transition 5 (waits for the brake)
    assert m.state == "SWITCHED ON"
    m.state = "SWITCH ON DISABLED"
    assert m.state == "SWITCH ON DISABLED"
    m.state = "OPERATION ENABLED"
    m.state = "QUICK STOP ACTIVE"
    assert m.state == "QUICK STOP ACTIVE"
    deadline = time.monotonic() + 2.0
    while m.state != "SWITCH ON DISABLED" and time.monotonic() < deadline:
        time.sleep(0.01)
    assert m.state == "SWITCH ON DISABLED"
    m.sdo[0x2700].raw = 0x5530
    deadline = time.monotonic() + 2.0
    while m.state != "FAULT" and time.monotonic() < deadline:
        time.sleep(0.01)
    assert m.state == "FAULT"
    m.sdo[0x2700].raw = 0
    m.reset_from_fault()
    assert m.state == "OPERATION ENABLED"
    frames = session.frames()
    assert controlwords(frames, sdo=True) == [0x06, 0x07, 0x0F, 0x07, 0x00,
                                              0x06, 0x07, 0x0F, 0x02, 0x00, 0x80,
                                              0x06, 0x07, 0x0F]
    modes = [f for f in frames if f.arbitration_id == 0x600 + NODE_ID
             and bytes(f.data)[1:3] == b"\x60\x60" and f.data[0] & 0xE0 == 0x20]
    assert len(modes) == 1


def test_emcy_reaches_the_master(session):
    m = session.master
    m.nmt.state = "OPERATIONAL"
    m.sdo[0x2700].raw = 0x4310
    deadline = time.monotonic() + 1.0
    while not m.emcy.active and time.monotonic() < deadline:
        time.sleep(0.01)
    assert m.emcy.active and m.emcy.active[0].code == 0x4310
    assert m.emcy.active[0].register & 0x08
