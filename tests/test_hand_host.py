"""The host's hand (hal_hil/hand.py) on the in-process bus with the firmware nodes directly, no
MuJoCo: a ServoNode on a rigid "finger" joint as the hand's drive (profile position), a drive on
a rigid joint as the one arm joint, and the wrist force/torque sensor node. Open, close and
center complete and say so on the wire as CiA 402 profile position does; stop_drives leaves the
hand's drive disabled with its brake closed; a fault or a lost drive fails the action."""

from __future__ import annotations

import itertools
import struct
from pathlib import Path

import can
import pytest

from firmware_model import DEFAULT_EDS, ServoNode
from firmware_model.cia402 import State
from firmware_model.ft_sensor import FT_EDS, ForceTorqueNode
from hal_hil.clock import VirtualClock
from hal_hil.config import ConfigError, load_robot_config
from hal_hil.hand import Hand, HandError
from hal_hil.master import Master
from sim_bridge.inproc_bus import InProcessBus, remove_channel
from sim_bridge.rigid_joint import RigidJoint

HAND, ARM, SENSOR = 7, 1, 8
CPU = 4096 / 0.002  # counts per m of opening: encoder 4096 per rev, lead 2 mm per rev
RATED_N = 40 / 3  # 0x6076 = 13333 mN: 0x6072 = 3000 per mille is the drive's 40 N
# the hand drive's commissioning (as a rack would store it): a linear axis in m and N
HAND_STORED = [(0x2010, 1, CPU), (0x2010, 2, 1), (0x608F, 1, 4096), (0x608F, 2, 1),
               (0x6076, 0, round(RATED_N * 1000)), (0x2400, 1, 3000.0), (0x2400, 2, 60.0),
               (0x2400, 3, 0.0), (0x2400, 4, 0.0), (0x2600, 1, 10), (0x2600, 2, 10),
               (0x6067, 0, 400), (0x2610, 0, 2000)]
_ids = itertools.count()


class Finger(RigidJoint):
    """The fingers' opening (m, N) as a rigid joint; ``object_width``: something that wide
    between the fingers, a stiff contact (20 N/mm) below it."""

    def __init__(self, width: float = 0.05, stiffness: float = 2e4) -> None:
        super().__init__(inertia=0.1, damping=5.0, pendulum=False, brake_holding_torque=30.0,
                         position=width)
        self.object_width: float | None = None
        self.stiffness = stiffness

    def load(self) -> float:
        w = self.object_width
        if w is not None and self.q < w:
            return -self.stiffness * (w - self.q) + 20.0 * self.qd  # pushes the fingers open
        return 0.0


def robot_yaml(tmp_path: Path, hand: str | None = None, sensor: str | None = None) -> Path:
    hand = f"""hand:
  name: gripper
  node_id: {HAND}
  eds: {DEFAULT_EDS}
  encoder_counts: 4096
  lead: 0.002
  limits: [0.0, 0.1]
  max_force: 40
  speed: 0.05
  acceleration: 0.5
  drive: {{brake_open_bit: 14, position_window: 0.0005}}
""" if hand is None else hand
    sensor = f"""force_sensor:
  name: wrist
  node_id: {SENSOR}
  eds: {FT_EDS}
""" if sensor is None else sensor
    p = tmp_path / "robot.yaml"
    p.write_text(f"""bus: {{interface: inproc, channel: bench, sync_period_us: 10000}}
master: {{node_id: 127, heartbeat_ms: 100, node_heartbeat_ms: 100, node_timeout_ms: 350}}
joints:
  - {{name: j1, node_id: {ARM}, eds: {DEFAULT_EDS}, counts_per_unit: 1000000,
      limits: [-3.0, 3.0], warning_margin: 0.1}}
{hand}{sensor}""")
    return p


class Bench:
    """The nodes on one bus connection, ticked at 1 ms by the wire's clock, and the host's
    master on another (virtual time: waiting runs the wire)."""

    def __init__(self, tmp_path: Path, wrench=None, yaml: Path | None = None) -> None:
        self.name = f"hand-bench-{next(_ids)}"
        self.bus = InProcessBus(self.name)
        self.wire = self.bus.wire
        self.frames: list[can.Message] = []
        self.wire.monitors.append(self.frames.append)
        self.finger = Finger()
        self.wrench = wrench or (lambda: (0.0,) * 6)
        self.hand_node = ServoNode(HAND, self.finger, self._tx, stored=HAND_STORED)
        self.arm_node = ServoNode(ARM, RigidJoint(), self._tx)
        self.sensor_node = ForceTorqueNode(SENSOR, lambda: self.wrench(), self._tx)
        self.nodes = [self.arm_node, self.hand_node, self.sensor_node]
        self.bus.add_listener(self._rx)
        for n in self.nodes:
            n.power_on()
        self.wire.call_every(1_000_000, self._tick)
        self.host_bus = InProcessBus(self.name)
        self.config = load_robot_config(yaml or robot_yaml(tmp_path))
        self.clock = VirtualClock(self.wire)
        self.master = Master(self.config, self.host_bus, self.clock)

    def _tx(self, can_id: int, data: bytes) -> None:
        self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    def _rx(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            return
        for n in self.nodes:
            n.on_frame(msg.arbitration_id, bytes(msg.data), msg.is_remote_frame)

    def _tick(self) -> None:
        for n in self.nodes:
            n.tick()
        self.finger.step(0.001)

    def start(self) -> Master:
        self.master.boot()
        self.master.start_sync()
        self.clock.sleep(0.05)
        return self.master

    @property
    def hand(self) -> Hand:
        assert self.master.hand is not None
        return self.master.hand

    def data(self, can_id: int, since: int = 0) -> list[bytes]:
        return [bytes(m.data) for m in self.frames[since:] if m.arbitration_id == can_id]

    def sdo_writes(self, node: int) -> list[tuple[int, int, bytes]]:
        """(index, sub, data bytes) of every expedited SDO download to ``node``."""
        out = []
        for d in self.data(0x600 + node):
            if d[0] & 0xE0 == 0x20 and d[0] & 0x02:
                n = 4 - ((d[0] >> 2) & 3) if d[0] & 0x01 else 4
                out.append((struct.unpack_from("<H", d, 1)[0], d[3], d[4:4 + n]))
        return out

    def controlwords(self, since: int = 0) -> list[int]:
        return [struct.unpack_from("<H", d)[0] for d in self.data(0x200 + HAND, since)]

    def close(self) -> None:
        self.master.close()
        self.host_bus.shutdown()
        self.bus.shutdown()
        remove_channel(self.name)


@pytest.fixture
def bench(tmp_path):
    b = Bench(tmp_path)
    yield b
    b.close()


def dedup(words: list[int]) -> list[int]:
    return [w for i, w in enumerate(words) if i == 0 or w != words[i - 1]]


# ---- boot and configuration ------------------------------------------------------------------
def test_the_hand_is_a_drive_of_the_master_but_not_a_joint(bench):
    cfg = bench.config
    assert [j.name for j in cfg.joints] == ["j1"] and cfg.hand is not None
    assert [d.node_id for d in cfg.drives] == [ARM, HAND]
    assert set(bench.master.joints) == {ARM, HAND}
    assert bench.hand.link is bench.master.joints[HAND]
    assert cfg.hand.joint.counts_per_unit == CPU and cfg.hand.limits == (0.0, 0.1)


def test_boot_maps_the_hands_pdos_and_profile_by_sdo(bench):
    bench.start()
    writes = {(i, s): int.from_bytes(d, "little") for i, s, d in bench.sdo_writes(HAND)}
    assert writes[(0x1A01, 1)] == 0x606C0020 and writes[(0x1A01, 2)] == 0x60770010
    assert writes[(0x1603, 1)] == 0x60720010 and writes[(0x1403, 2)] == 255
    assert writes[(0x1601, 1)] == 0x607A0020 and writes[(0x1601, 0)] == 1  # no feed-forward
    assert writes[(0x6081, 0)] == round(0.05 * CPU)  # speed, m/s in counts/s
    assert writes[(0x6083, 0)] == writes[(0x6084, 0)] == round(0.5 * CPU)
    assert writes[(0x607D, 1)] == 0 and writes[(0x607D, 2)] == round(0.1 * CPU)
    assert writes[(0x6065, 0)] == round(0.11 * CPU)
    assert (0x2500, 1) not in writes  # no warning tracks for the hand
    assert bench.hand_node.nmt.state.name == "OPERATIONAL"
    assert bench.hand.link.rated_torque == pytest.approx(RATED_N, abs=1e-3)
    assert bench.hand.done and bench.hand.failed is None and not bench.hand.holding
    assert bench.hand.width() == pytest.approx(0.05, abs=1e-4)


# ---- the actions -------------------------------------------------------------------------------
def test_open_then_close_on_nothing(bench):
    bench.start()
    hand = bench.hand
    mark = len(bench.frames)
    hand.open()
    assert not hand.done and hand.busy  # started, not finished: the call returned at once
    hand.wait(3.0)
    assert hand.done and not hand.holding and hand.width() == pytest.approx(0.1, abs=5e-4)
    # the CiA 402 profile-position handshake on the wire, in order
    assert dedup(bench.controlwords(mark)) == [0x06, 0x0F, 0x3F, 0x0F]
    assert bench.data(0x300 + HAND, mark) == [struct.pack("<i", round(0.1 * CPU))]
    assert bench.data(0x500 + HAND, mark) == [struct.pack("<H", 3000)]  # 40 N of 13.33 N
    mark = len(bench.frames)
    hand.close(10.0)
    hand.wait(4.0)
    assert hand.done and not hand.holding and hand.width() == pytest.approx(0.0, abs=5e-4)
    assert bench.data(0x300 + HAND, mark) == [struct.pack("<i", 0)]
    assert bench.data(0x500 + HAND, mark) == [struct.pack("<H", 750)]  # 10 N
    assert dedup(bench.controlwords(mark)) == [0x3F, 0x0F]  # enabled already
    assert bench.hand_node.drive.sm.state is State.OPERATION_ENABLED


def test_target_is_latched_before_the_new_set_point_bit(bench):
    bench.start()
    mark = len(bench.frames)
    bench.hand.open()
    bench.hand.wait(3.0)
    ids = [(m.arbitration_id, bytes(m.data)) for m in bench.frames[mark:]]
    target = next(i for i, (c, _) in enumerate(ids) if c == 0x300 + HAND)
    setpoint = next(i for i, (c, d) in enumerate(ids) if c == 0x200 + HAND and d[0] == 0x3F)
    assert any(c == 0x080 for c, _ in ids[target:setpoint])  # a SYNC latched the target


def test_center_grips_the_object_with_the_force(bench):
    bench.start()
    hand = bench.hand
    bench.finger.object_width = 0.03
    hand.center(20.0)
    hand.wait(4.0)
    assert hand.done and hand.holding and hand.failed is None
    assert hand.grip_force() == pytest.approx(20.0, rel=0.1)
    assert hand.width() == pytest.approx(0.03 - 20.0 / 2e4, abs=5e-4)  # squeezing it
    assert bench.data(0x500 + HAND)[-1] == struct.pack("<H", 1500)
    bench.clock.sleep(0.2)
    assert hand.holding  # held on
    hand.open()
    assert not hand.holding
    hand.wait(3.0)
    assert hand.width() == pytest.approx(0.1, abs=5e-4)


def test_close_on_an_object_holds_it(bench):
    bench.start()
    bench.finger.object_width = 0.06
    bench.hand.close(15.0)
    bench.hand.wait(4.0)
    assert bench.hand.holding and bench.hand.grip_force() == pytest.approx(15.0, rel=0.1)


def test_center_on_nothing_fails(bench):
    bench.start()
    bench.hand.center(10.0)
    with pytest.raises(HandError, match="center met no resistance"):
        bench.hand.wait(4.0)
    assert not bench.hand.done and "closed to 0.00" in bench.hand.failed


def test_forces_outside_the_hands_range_are_refused(bench):
    bench.start()
    for bad in (0.0, -1.0, 41.0, float("nan")):
        with pytest.raises(HandError, match="grip force"):
            bench.hand.center(bad)
    assert bench.hand.done  # nothing started


# ---- safety ------------------------------------------------------------------------------------
def test_stop_drives_leaves_the_hand_disabled_with_its_brake_closed(bench):
    m = bench.start()
    bench.finger.object_width = 0.03
    bench.hand.center(20.0)
    bench.hand.wait(4.0)
    mark = len(bench.frames)
    assert m.stop_drives() == []
    words = bench.controlwords(mark)
    assert words[0] == 0x0002 and words[-1] == 0x0000  # quick stop, then disable voltage
    node = bench.hand_node
    assert node.drive.sm.state is State.SWITCH_ON_DISABLED and node.drive.brake.is_closed
    assert bench.finger.brake_engaged and m.joints[HAND].disabled_seen()
    assert not bench.hand.holding and bench.hand.failed is None  # it had finished
    bench.hand.open()  # a new action after the stop enables the drive again
    bench.hand.wait(3.0)
    assert bench.hand.width() == pytest.approx(0.1, abs=5e-4)
    m.close()
    assert node.drive.brake.is_closed and node.drive.sm.state is State.SWITCH_ON_DISABLED


def test_leaving_the_master_mid_action_stops_the_hand(bench):
    m = bench.start()
    bench.hand.open()
    bench.clock.sleep(0.3)
    m.close()
    assert bench.hand_node.drive.sm.state is State.SWITCH_ON_DISABLED
    assert bench.hand_node.drive.brake.is_closed
    assert "stopping the drives" in bench.hand.failed


def test_a_hand_drive_that_faults_fails_the_action(bench):
    m = bench.start()
    bench.hand.open()
    bench.clock.sleep(0.2)
    m.write(m.joints[HAND], 0x2700, 0, 0x4310)  # the drive's simulated fault
    with pytest.raises(HandError, match="drive fault, error code 0x4310"):
        bench.hand.wait(2.0)
    assert bench.hand_node.drive.sm.state in (State.FAULT_REACTION_ACTIVE, State.FAULT)


def test_a_lost_hand_drive_fails_the_action(bench):
    bench.start()
    bench.hand.open()
    bench.clock.sleep(0.1)
    bench.hand_node.power_off()
    with pytest.raises(HandError, match="drive lost"):
        bench.hand.wait(2.0)


def test_an_action_that_takes_too_long_fails(tmp_path):
    text = robot_yaml(tmp_path).read_text().replace("  speed: 0.05", "  speed: 0.001\n"
                                                    "  timeout_ms: 300")
    (tmp_path / "robot.yaml").write_text(text)
    b = Bench(tmp_path, yaml=tmp_path / "robot.yaml")
    try:
        b.start()
        b.hand.open()
        with pytest.raises(HandError, match="open not done within 300 ms"):
            b.hand.wait(2.0)
    finally:
        b.close()


def test_a_warning_margin_writes_the_tracks_and_keeps_the_targets_off_them(tmp_path):
    text = robot_yaml(tmp_path).read_text().replace("  limits: [0.0, 0.1]",
                                                    "  limits: [0.0, 0.1]\n"
                                                    "  warning_margin: 0.004")
    (tmp_path / "robot.yaml").write_text(text)
    b = Bench(tmp_path, yaml=tmp_path / "robot.yaml")
    try:
        b.start()
        tracks = [struct.unpack("<f", d)[0] for i, s, d in b.sdo_writes(HAND) if i == 0x2500]
        assert tracks[-4:] == pytest.approx([0.004, 0.096, 0.0, 0.1])  # W1, W2, L1, L2
        b.hand.open()
        b.hand.wait(3.0)
        assert b.hand.width() == pytest.approx(0.096, abs=5e-4)  # W2: reached, reported
        b.hand.close(10.0)
        b.hand.wait(4.0)
        assert b.hand.width() == pytest.approx(0.004, abs=5e-4) and not b.hand.holding
    finally:
        b.close()


# ---- configuration -----------------------------------------------------------------------------
def test_no_hand_without_the_section(tmp_path):
    p = robot_yaml(tmp_path, hand="", sensor="")
    b = Bench(tmp_path, yaml=p)
    try:
        assert b.master.hand is None and b.master.force_sensor is None
        assert b.config.drives == b.config.joints
    finally:
        b.close()


@pytest.mark.parametrize(("edit", "key", "reason"), [
    ("  limits: [0.0, 0.1]", "hand.limits", "0 <= closed < open"),
    ("  max_force: 40", "hand.max_force", "missing"),
    ("  node_id: 7", "hand.node_id", "used twice"),
    ("  lead: 0.002", "hand.lead", "give lead"),
    ("  speed: 0.05", "hand.colour", "unknown key"),
    ("  acceleration: 0.5", "hand.warning_margin", "must be 0..0.04995"),
])
def test_bad_hand_config_names_file_and_key(tmp_path, edit, key, reason):
    p = robot_yaml(tmp_path)
    replacement = {"  limits: [0.0, 0.1]": "  limits: [0.1, 0.0]", "  max_force: 40": "",
                   "  node_id: 7": "  node_id: 1", "  lead: 0.002": "",
                   "  speed: 0.05": "  speed: 0.05\n  colour: red",
                   "  acceleration: 0.5": "  acceleration: 0.5\n  warning_margin: 0.05"}[edit]
    p.write_text(p.read_text().replace(edit, replacement, 1))
    with pytest.raises(ConfigError) as err:
        load_robot_config(p)
    assert err.value.key == key and reason in err.value.reason
    assert str(p) in str(err.value)


def test_the_hands_drive_keys_it_cannot_use_are_refused(tmp_path):
    p = robot_yaml(tmp_path)
    p.write_text(p.read_text().replace("drive: {brake_open_bit: 14,",
                                       "drive: {feed_forward: torque, brake_open_bit: 14,"))
    with pytest.raises(ConfigError, match=r"hand\.drive\.feed_forward: not used by the hand"):
        load_robot_config(p)


def test_a_second_stop_right_after_a_hand_action_began_still_leaves_the_hand_off(bench):
    """stop_drives (a program's error), the hand asked to open, stop_drives again before the
    next SYNC (Ctrl-C): the action is ended by the second stop, not let through to enable
    the drive after it (the hand's drive ends disabled, its brake closed)."""
    from firmware_model.cia402 import State
    m = bench.start()
    assert m.stop_drives() == []
    bench.hand.open()
    m.stop_drives()
    bench.clock.sleep(0.5)
    node = bench.hand_node
    assert node.drive.sm.state is State.SWITCH_ON_DISABLED and node.drive.brake.is_closed
    assert "the host is stopping the drives" in (bench.hand.failed or "")
