"""The hand scene (configs/stanford_arm_hand.xml, configs/stanford_arm_hand.yaml; docs/scene.md):
the arm's kinematics kept, a pick-and-place held by contact and friction alone through the
rack's seven drives, the wrist sensor's wrench, the ``objects:`` and ``sensors:`` keys, and the
rack hosting a node that is not a joint.

The pick-and-place runs the real drives (CSP, streamed by the demo's small master) on the
in-process bus; the test reads the simulator (where the block is) but commands only through the
bus. Nothing holds the block but the pads: no weld, no equality on it, its qpos never written
after the start.
"""

from __future__ import annotations

import math
import struct

import can
import mujoco
import numpy as np
import pytest

from hal_hil.frames import Frame, rot
from hal_hil.kinematics import ArmKinematics, StanfordArmIK
from sim_bridge.arm_demo import CspStreamer, quintic
from sim_bridge.config import ConfigError, SensorConfig, load_rack_config
from sim_bridge.embedded import DEFAULT_CONFIG, EmbeddedArm
from sim_bridge.inproc_bus import InProcessBus, remove_channel
from sim_bridge.plant import JointSpec, MujocoPlant, contacts
from sim_bridge.rack import Rack

CONFIGS = DEFAULT_CONFIG.parent
HAND_CONFIG = CONFIGS / "stanford_arm_hand.yaml"
HAND_MODEL = CONFIGS / "stanford_arm_hand.xml"
ARM = ["j1_waist", "j2_shoulder", "j3_boom", "j4_wrist_roll", "j5_wrist_pitch", "j6_tool_roll"]
DOWN = rot("Y", math.pi / 2)  # the tool's x (out of the hand) along world -z; fingers open in y
BLOCK = np.array([0.9, 0.0, 0.42])  # the block's centre on the table (top z = 0.40)
PLACE = BLOCK + np.array([0.0, 0.2, 0.0])  # 0.2 m sideways
UP = np.array([0.0, 0.0, 0.1])
OPEN = 0.07  # m: the opening to approach with (the block is 0.04 wide)
GRIP = 20.0  # N: the squeeze (0x6072), against weight / (2 mu) = 0.98 N
RATED = 40.0 / 3.0  # N: the hand drive's 0x6076 (max_torque / 3, the rack's commissioning)
G = 9.81


def _hand_mass(model: mujoco.MjModel) -> float:
    return float(model.body_subtreemass[model.body("hand").id])


# ---- the model ------------------------------------------------------------------------------

def test_the_hand_model_keeps_the_arm_and_its_closed_form_inverse():
    bare, hand = ArmKinematics(CONFIGS / "stanford_arm.xml", ARM), ArmKinematics(HAND_MODEL, ARM)
    assert [(lim.low, lim.high, lim.prismatic) for lim in hand.limits] == \
        [(lim.low, lim.high, lim.prismatic) for lim in bare.limits]
    ik = StanfordArmIK(hand)  # refuses a model that is not RRP with an X-Y-X wrist
    assert ik.tool_offset == pytest.approx([0.29, 0.0, 0.0], abs=1e-12)
    rng = np.random.default_rng(12)
    for _ in range(50):
        q = np.array([rng.uniform(lim.low, lim.high) * 0.9 for lim in hand.limits])
        # the same arm up to the tool body: the tool body's frame is the bare model's
        bare.forward(q), hand.forward(q)
        tool_b, tool_h = bare.model.body("tool").id, hand.model.body("tool").id
        assert hand.data.xpos[tool_h] == pytest.approx(bare.data.xpos[tool_b], abs=1e-12)
        assert hand.data.xmat[tool_h] == pytest.approx(bare.data.xmat[tool_b], abs=1e-12)
        if abs(math.sin(q[4])) < 0.05:
            continue
        goal = hand.forward(q)
        back = hand.forward(ik.inverse(goal, current=q))
        assert back.close_to(goal, 1e-9, 1e-9)


def test_the_tool_site_is_the_grip_centre_between_the_pads():
    m = mujoco.MjModel.from_xml_path(str(HAND_MODEL))
    d = mujoco.MjData(m)
    d.qpos[m.joint("j7_hand").qposadr[0]] = 0.04
    d.qpos[m.joint("j7_hand_b").qposadr[0]] = 0.02  # (the equality's half)
    mujoco.mj_kinematics(m, d)
    site = d.site("payload")
    rot_site = site.xmat.reshape(3, 3)
    faces = []
    for pad in ("pad_a", "pad_b"):
        g = d.geom(pad)
        local = rot_site.T @ (g.xpos - site.xpos)
        assert local[0] == pytest.approx(0.0, abs=1e-12)  # level with the site along the tool
        faces.append(local[1] - math.copysign(m.geom(pad).size[1], local[1]))  # inner face
    assert faces == pytest.approx([0.02, -0.02], abs=1e-12)  # the opening, centred


def test_the_wrist_sensor_reads_the_hand_weight_in_its_own_frame():
    """Held on its brakes with the hand level (site z = world z): the arm holds the hand up
    (+Fz) and against its overhang (-Ty). MuJoCo's convention: the parent's wrench on the
    site body's subtree, about the site, in the site frame."""
    cfg = load_rack_config(HAND_CONFIG)
    plant = MujocoPlant(cfg.model, [JointSpec(j.name, 1e6, j.brake.holding) for j in cfg.joints],
                        objects=cfg.objects)
    for _ in range(300):
        plant.step(0.001)
    m = plant.model
    hand = m.body("hand").id
    weight = _hand_mass(m) * G
    com = plant.data.subtree_com[hand] - plant.data.site("wrist_ft").xpos
    fx, fy, fz, tx, ty, tz = plant.wrench("wrist_ft")
    assert plant.wrench("wrist_force") == (fx, fy, fz, tx, ty, tz)
    assert (fx, fy, fz) == pytest.approx((0.0, 0.0, weight), abs=0.02)
    assert (tx, ty, tz) == pytest.approx((0.0, -weight * com[0], 0.0), abs=0.005)
    with pytest.raises(ValueError, match="needs a <force> and a <torque>"):
        plant.wrench("payload")
    with pytest.raises(ValueError, match="no site or force sensor"):
        plant.wrench("nowhere")


# ---- pick and place through the rack ---------------------------------------------------------

class PickAndPlace:
    """The rack's seven drives in CSP, joint moves between closed-form solutions."""

    def __init__(self, arm: EmbeddedArm) -> None:
        self.arm = arm
        self.kin = ArmKinematics(arm.config.model, ARM)
        self.ik = StanfordArmIK(self.kin)
        self.host = CspStreamer(arm, 10_000)
        self.host.enable_csp()
        self.q = list(arm.plant.qpos)
        for _ in range(10):  # the brakes open
            self.host.cycle(self.q)

    def solve(self, p: np.ndarray, near: list[float]) -> list[float]:
        return [float(x) for x in self.ik.inverse(Frame.at(p, DOWN), current=near)]

    def move(self, arm_q: list[float], opening: float, seconds: float, hold: float = 0.3,
             each=None) -> None:
        q0, q1 = self.q, [*arm_q, opening]
        n = round(seconds / 0.01)
        for k in range(n + round(hold / 0.01)):
            self.host.cycle([quintic(a, b, k / n) for a, b in zip(q0, q1, strict=True)])
            if each is not None:
                each()
        self.q = q1

    def grip_force(self, newtons: float) -> None:
        self.host.nodes[6].sdo[0x6072].raw = round(newtons / RATED * 1000)

    def block(self) -> np.ndarray:
        return self.arm.plant.body_pose("block")[0]

    def tool(self) -> np.ndarray:
        return self.kin.forward(self.arm.plant.qpos[:6]).position


@pytest.fixture(scope="module")
def pick_and_place():
    """One run, its measurements for the tests below."""
    with EmbeddedArm(HAND_CONFIG) as arm:
        run = PickAndPlace(arm)
        plant = arm.plant
        out: dict = {"block_start": run.block()}
        qa = run.solve(BLOCK + UP, [0.0] * 6)
        qg = run.solve(BLOCK, qa)
        qb = run.solve(PLACE + UP, qa)
        qp = run.solve(PLACE, qb)
        out["joints"] = {"above": qa, "grip": qg, "above_place": qb, "place": qp}
        run.move(qa, OPEN, 2.0)
        out["wrench_hand"] = plant.wrench("wrist_ft")
        run.move(qg, OPEN, 1.5)
        run.grip_force(GRIP)
        run.move(qg, 0.0, 0.5, hold=0.5)  # close: CSP target inside the block, 0x6072 limits
        out["squeeze"] = -float(plant.data.ctrl[plant.actuator_ids[6]])
        out["opening"] = float(plant.qpos[6])
        run.move(qa, 0.0, 1.5)
        out["wrench_held"] = plant.wrench("wrist_ft")
        out["lifted"] = run.block()
        held_at = run.block() - run.tool()
        touching: set[tuple[str, str]] = set()
        lowest = [math.inf]

        def watch() -> None:
            touching.update((a, b) for a, b, _ in contacts(plant.model, plant.data)
                            if "block" in (a, b))
            lowest[0] = min(lowest[0], run.block()[2])

        run.move(qb, 0.0, 2.0, each=watch)
        out["slip"] = run.block() - run.tool() - held_at
        out["touching"], out["lowest"] = touching, lowest[0]
        run.move(qp, 0.0, 1.5)
        run.move(qp, OPEN, 0.5)
        run.move(qb, OPEN, 1.0)
        out["block_end"], out["quat_end"] = plant.body_pose("block")
        out["tool_end"] = run.tool()
        out["states"] = {n.drive.sm.state.name for n in arm.nodes}
        yield out


def test_the_block_is_picked_moved_and_placed_by_friction_alone(pick_and_place):
    r = pick_and_place
    assert r["states"] == {"OPERATION_ENABLED"}
    assert r["squeeze"] == pytest.approx(GRIP, rel=0.01)  # the drive's output at its limit
    assert r["opening"] == pytest.approx(0.04, abs=0.001)  # the pads on the block's faces
    assert r["lifted"][2] > BLOCK[2] + 0.095  # lifted with the hand
    # carried by the pads alone: no contact with the table or floor on the way
    assert r["touching"] <= {("block", "pad_a"), ("block", "pad_b"), ("pad_a", "block"),
                             ("pad_b", "block")}
    assert r["lowest"] > BLOCK[2] + 0.09
    assert np.linalg.norm(r["slip"]) < 1e-3  # m of slip in the hand over the sideways move
    error = r["block_end"] - PLACE
    assert np.linalg.norm(error) < 5e-3, error
    assert abs(r["quat_end"][0]) > math.cos(0.05 / 2)  # upright and square: within 0.05 rad
    assert r["tool_end"][2] > PLACE[2] + 0.09  # and the hand went away without it


def test_the_wrist_sensor_weighs_the_hand_and_what_it_holds(pick_and_place):
    """Pointing down (site x = world -z): Fx = -(weight carried), the rest about 0."""
    r = pick_and_place
    model = mujoco.MjModel.from_xml_path(str(HAND_MODEL))
    hand, block = _hand_mass(model) * G, float(model.body("block").mass[0]) * G
    assert r["wrench_hand"][0] == pytest.approx(-hand, abs=0.05)
    assert r["wrench_held"][0] == pytest.approx(-(hand + block), abs=0.05)
    assert np.abs(r["wrench_held"][1:3]).max() < 0.05
    assert np.abs(r["wrench_held"][3:]).max() < 0.01


def test_the_hand_grips_in_profile_position_with_its_force_limit():
    """Mode 1 (the hand's own profile to a set point inside the block, 0x6072 limiting the
    squeeze) beside the arm's CSP: the drive stays enabled, at its limit (bit 11), the
    following error inside 0x6065 (no bit 13), the target not reached (no bit 10)."""
    with EmbeddedArm(HAND_CONFIG) as arm:
        run = PickAndPlace(arm)
        qa = run.solve(BLOCK + UP, [0.0] * 6)
        qg = run.solve(BLOCK, qa)
        run.move(qa, OPEN, 2.0)
        run.move(qg, OPEN, 1.5)
        hand = run.host.nodes[6]
        run.grip_force(GRIP)
        hand.sdo[0x6060].raw = 1
        hand.sdo[0x607A].raw = 0
        hand.sdo[0x6040].raw = 0x0F
        hand.sdo[0x6040].raw = 0x1F  # new set point
        for _ in range(50):
            run.host.cycle([*qg, OPEN])  # (RPDO2's target: not the mode's, ignored)
        plant = arm.plant
        assert plant.qpos[6] == pytest.approx(0.04, abs=0.001)
        assert -plant.data.ctrl[plant.actuator_ids[6]] == pytest.approx(GRIP, rel=0.01)
        sw = hand.sdo[0x6041].raw
        assert sw & 0x6F == 0x27 and sw & 0x0800 and not sw & 0x2400
        run.move(qa, OPEN, 1.0)  # (the hand's CSP target is ignored in mode 1)
        assert run.block()[2] > BLOCK[2] + 0.095


# ---- config: objects and sensors -------------------------------------------------------------

def _config(tmp_path, replace: str, by: str):
    text = HAND_CONFIG.read_text()
    assert replace in text
    p = tmp_path / "rack.yaml"
    p.write_text(text.replace(replace, by))
    (tmp_path / HAND_MODEL.name).write_text(HAND_MODEL.read_text())
    return p


OBJECTS = "objects:\n  - name: block                # 0.04 m cube, 0.2 kg, resting on the table\n" \
          "    pos: [0.9, 0.0, 0.42]\n"


def test_objects_put_the_block_where_the_config_says(tmp_path):
    p = _config(tmp_path, OBJECTS, "objects:\n  - {name: block, pos: [0.8, -0.1, 0.42], "
                                   "euler: [0, 0, 0.5]}\n")
    with EmbeddedArm(p) as arm:
        pos, quat = arm.plant.body_pose("block")
        assert pos == pytest.approx([0.8, -0.1, 0.42], abs=1e-5)  # (powered on: 2 ms)
        assert quat == pytest.approx([math.cos(0.25), 0, 0, math.sin(0.25)], abs=1e-9)
        arm.run_for(0.5)
        assert arm.plant.body_pose("block")[0] == pytest.approx([0.8, -0.1, 0.42], abs=1e-4)


@pytest.mark.parametrize(("entries", "key", "reason"), [
    ("objects: [{pos: [0, 0, 1]}]", "objects[0].name", "missing"),
    ("objects: [{name: cube, pos: [0, 0, 1]}]", "objects[0].name", "no body 'cube'"),
    ("objects: [{name: hand, pos: [0, 0, 1]}]", "objects[0].name", "has no free joint"),
    ("objects: [{name: block}]", "objects[0].pos", "missing"),
    ("objects: [{name: block, pos: [0, 0, 1], size: 2}]", "objects[0].size", "unknown key"),
    ("objects: [{name: block, pos: [0, 0, 1]}, {name: block, pos: [0, 0, 2]}]",
     "objects[1].name", "named twice"),
    ("objects: [{name: block, pos: [0, 0, 1], quat: [0, 0, 0, 0]}]", "objects[0].quat",
     "must not be zero"),
])
def test_a_bad_object_entry_is_refused_naming_its_key(tmp_path, entries, key, reason):
    with pytest.raises(ConfigError) as exc:
        load_rack_config(_config(tmp_path, OBJECTS, entries + "\n"))
    assert exc.value.key == key and reason in exc.value.reason


SENSORS = "sensors:\n  - kind: force_torque\n    node_id: 8\n"


@pytest.mark.parametrize(("entries", "key", "reason"), [
    ("sensors: [{kind: camera, node_id: 8, site: wrist_ft}]", "sensors[0].kind", "must be one"),
    ("sensors: [{kind: force_torque, node_id: 3, site: wrist_ft}]", "sensors[0].node_id",
     "used twice"),
    ("sensors: [{kind: force_torque, node_id: 128, site: wrist_ft}]", "sensors[0].node_id",
     "1..127"),
    ("sensors: [{kind: force_torque, node_id: 8, site: wrist}]", "sensors[0].site",
     "no site 'wrist'"),
    ("sensors: [{kind: force_torque, node_id: 8}]", "sensors[0].site", "missing"),
])
def test_a_bad_sensor_entry_is_refused_naming_its_key(tmp_path, entries, key, reason):
    text = HAND_CONFIG.read_text()
    start = text.index(SENSORS)
    end = text.index("joints:")
    p = tmp_path / "rack.yaml"
    p.write_text(text[:start] + entries + "\n" + text[end:])
    (tmp_path / HAND_MODEL.name).write_text(HAND_MODEL.read_text())
    with pytest.raises(ConfigError) as exc:
        load_rack_config(p)
    assert exc.value.key == key and reason in exc.value.reason


def test_a_block_in_the_hand_at_the_start_is_refused_but_one_on_the_table_is_not(tmp_path):
    # the hand at q = 0 points along +x at z = 0.75, its grip centre at x = 1.05
    p = _config(tmp_path, OBJECTS, "objects: [{name: block, pos: [1.0, 0.0, 0.75]}]\n")
    with pytest.raises(ValueError, match="overlap by"):
        EmbeddedArm(p)
    with EmbeddedArm(HAND_CONFIG) as arm:  # resting on the table: a contact, not the arm's
        assert any("block" in (a, b) for a, b, _ in contacts(arm.plant.model, arm.plant.data))


# ---- the rack hosting a node that is not a joint ---------------------------------------------

class StandInSensor:
    """The members the rack uses of a sensor node (sim_bridge.rack_nodes.RackNode)."""

    def __init__(self, sc: SensorConfig, wrench, transmit, servo_period_us: int) -> None:
        self.node_id = sc.node_id
        self.now_us = -1
        self.wrench, self.transmit, self.period = wrench, transmit, servo_period_us
        self.frames: list[tuple[int, bytes, bool]] = []
        self.calls: list[str] = []
        self.ticks = 0
        self.states: list[can.BusState] = []

    def power_on(self) -> None:
        self.calls.append(f"power_on at {self.now_us}")
        self.transmit(0x700 + self.node_id, b"\x00")  # boot-up

    def on_frame(self, can_id: int, data: bytes, is_remote: bool = False) -> None:
        self.frames.append((can_id, data, is_remote))

    def sync_received(self) -> None:
        self.calls.append("sync")

    def transmit_sync_pdos(self) -> None:
        self.calls.append("pdos")
        self.transmit(0x180 + self.node_id, struct.pack("<f", self.wrench()[0]))

    def tick(self) -> None:
        self.ticks += 1

    def can_state_changed(self, state: can.BusState) -> None:
        self.states.append(state)


def test_the_rack_hosts_a_sensor_node_beside_the_drives():
    cfg = load_rack_config(HAND_CONFIG)
    rack_bus = InProcessBus("hand-scene-sensor", bitrate=cfg.bitrate)
    host = InProcessBus("hand-scene-sensor", bitrate=cfg.bitrate)
    wire = rack_bus.wire
    seen: list[can.Message] = []
    try:
        rack = Rack(cfg, rack_bus, lambda: wire.now_ns // 1000, sensor_factory=StandInSensor)
        rack_bus.add_listener(rack.on_message)
        rack.attach_virtual(wire)
        host.add_listener(seen.append)
        (s,) = rack.sensors
        assert isinstance(s, StandInSensor) and s.period == 1000
        rack.power_on()
        wire.run_for(0.01)
        assert s.calls == [f"power_on at {rack.started_us}"]
        assert any(m.arbitration_id == 0x708 for m in seen)  # its frames go on the bus
        assert s.ticks == (rack.nodes[0].now_us - rack.started_us) // 1000 > 0
        for can_id, data in ((0x000, b"\x01\x00"), (0x608, b"\x40\x00\x10\x00" + bytes(4)),
                             (0x601, b"\x40\x00\x10\x00" + bytes(4)), (0x080, b"")):
            host.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        wire.run_for(0.01)
        # every frame but SYNC reaches it (another node's SDO too: it filters for itself)
        assert [f[0] for f in s.frames] == [0x000, 0x608, 0x601]
        assert s.calls[1:] == ["sync", "pdos"]
        (pdo,) = [m for m in seen if m.arbitration_id == 0x188]
        assert struct.unpack("<f", bytes(pdo.data))[0] == pytest.approx(
            rack.plant.wrench("wrist_ft")[0], abs=1e-3)
    finally:
        host.shutdown()
        rack_bus.shutdown()
        remove_channel("hand-scene-sensor")


def test_the_rack_builds_the_force_torque_node_of_the_config():
    ft = pytest.importorskip("firmware_model.ft_sensor")
    with EmbeddedArm(HAND_CONFIG) as arm:
        (s,) = arm.rack.sensors
        assert isinstance(s, ft.ForceTorqueNode) and s.node_id == 8
