"""Obstacles: the rack config's ``obstacles:`` key, the arm's collision geometry, and a guarded
move of the waist into a post that a torque monitor on the drive's 0x6077 stops.

The arm's links collide only with obstacles (never with each other or the floor), so the bare
model, which the host also loads for its inverse dynamics, has no contact in any pose.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from firmware_model.cia402 import State
from firmware_model.drive import EMCY_FOLLOWING_ERROR
from hal_hil.dynamics import ArmModel
from sim_bridge.arm_demo import CspStreamer
from sim_bridge.config import ConfigError, load_rack_config
from sim_bridge.embedded import DEFAULT_CONFIG, EmbeddedArm
from sim_bridge.plant import JointSpec, MujocoPlant, contacts

CONFIGS = DEFAULT_CONFIG.parent
OBSTACLE_CONFIG = CONFIGS / "stanford_arm_obstacle.yaml"
# j1_waist where the boom first touches the post, the other joints at 0 (bisected in the plant)
CONTACT = 0.35647
GOAL = 0.6  # rad: where the guarded move is headed, beyond the post
SPEED = 0.2  # rad/s: a slow approach
ACCEL = 1.0  # rad/s^2: the trapezoid's ramps (an abrupt stop at the goal costs ~30 N m)
GUARD = 40.0  # N m: the torque monitor's threshold on the waist
SYNC_S = 0.01


# ---- config --------------------------------------------------------------------------------

def _config_with(tmp_path, obstacles_yaml: str):
    text = DEFAULT_CONFIG.read_text() + "\n" + obstacles_yaml + "\n"
    p = tmp_path / "rack.yaml"
    p.write_text(text)
    (tmp_path / "stanford_arm.xml").write_text((CONFIGS / "stanford_arm.xml").read_text())
    return p


@pytest.mark.parametrize(("entries", "key", "reason"), [
    ("obstacles: 5", "obstacles", "must be list"),
    ("obstacles: [5]", "obstacles[0]", "must be a mapping"),
    ("obstacles: [{pos: [0, 0, 1], size: [1, 1, 1]}]", "obstacles[0].name", "missing"),
    ("obstacles: [{name: '', pos: [0, 0, 1], size: [1, 1, 1]}]", "obstacles[0].name",
     "must not be empty"),
    ("obstacles: [{name: a, size: [1, 1, 1]}]", "obstacles[0].pos", "missing"),
    ("obstacles: [{name: a, pos: [0, 0, 1]}]", "obstacles[0].size", "missing"),
    ("obstacles: [{name: a, pos: [0, 1], size: [1, 1, 1]}]", "obstacles[0].pos",
     "must be a list of 3 numbers"),
    ("obstacles: [{name: a, pos: [0, x, 1], size: [1, 1, 1]}]", "obstacles[0].pos",
     "must be a list of 3 numbers"),
    ("obstacles: [{name: a, pos: [0, .nan, 1], size: [1, 1, 1]}]", "obstacles[0].pos",
     "must be a list of 3 numbers"),
    ("obstacles: [{name: a, pos: [0, true, 1], size: [1, 1, 1]}]", "obstacles[0].pos",
     "must be a list of 3 numbers"),
    ("obstacles: [{name: a, pos: [0, 0, 1], size: [1, 0, 1]}]", "obstacles[0].size",
     "must all be positive"),
    ("obstacles: [{name: a, pos: [0, 0, 1], size: [1, 1, 1], euler: [0, 0]}]",
     "obstacles[0].euler", "must be a list of 3 numbers"),
    ("obstacles: [{name: a, pos: [0, 0, 1], size: [1, 1, 1], quat: [0, 0, 0, 0]}]",
     "obstacles[0].quat", "must not be zero"),
    ("obstacles: [{name: a, pos: [0, 0, 1], size: [1, 1, 1], euler: [0, 0, 1],"
     " quat: [1, 0, 0, 0]}]", "obstacles[0].quat", "give euler or quat, not both"),
    ("obstacles: [{name: a, pos: [0, 0, 1], size: [1, 1, 1], eular: [0, 0, 1]}]",
     "obstacles[0].eular", "unknown key"),
    ("obstacles: [{name: a, pos: [2, 0, 1], size: [.1, .1, .1]},"
     " {name: a, pos: [-2, 0, 1], size: [.1, .1, .1]}]", "obstacles[1].name", "named twice"),
    ("obstacles: [{name: floor, pos: [2, 0, 1], size: [.1, .1, .1]}]", "obstacles[0].name",
     "already a geom of stanford_arm.xml"),
])
def test_bad_obstacle_entries_give_one_line_errors(tmp_path, entries, key, reason):
    p = _config_with(tmp_path, entries)
    with pytest.raises(ConfigError) as err:
        load_rack_config(p)
    assert err.value.key == key, str(err.value)
    assert reason in err.value.reason
    assert str(err.value).startswith(f"{p}: {key}: ") and "\n" not in str(err.value)


def test_obstacle_entries_are_read_in_si_units_with_a_unit_quaternion(tmp_path):
    p = _config_with(tmp_path, "obstacles:\n"
                     "  - {name: a, pos: [1, 2, 3], size: [0.1, 0.2, 0.3], quat: [2, 0, 0, 2]}\n"
                     "  - {name: b, pos: [-1, 0, 0.5], size: [1, 1, 0.5]}")
    a, b = load_rack_config(p).obstacles
    assert (a.name, a.pos, a.size) == ("a", (1.0, 2.0, 3.0), (0.1, 0.2, 0.3))
    assert a.quat == pytest.approx((2 ** -0.5, 0.0, 0.0, 2 ** -0.5))
    assert b.quat == (1.0, 0.0, 0.0, 0.0)
    assert load_rack_config(DEFAULT_CONFIG).obstacles == ()
    assert load_rack_config(_config_with(tmp_path, "obstacles:")).obstacles == ()


def test_the_obstacle_rack_is_the_default_rack_plus_one_post():
    base, ob = load_rack_config(DEFAULT_CONFIG), load_rack_config(OBSTACLE_CONFIG)
    assert ob.joints == base.joints and ob.model == base.model
    assert ob.bitrate == base.bitrate and ob.sync_period_us == base.sync_period_us
    (post,) = ob.obstacles
    assert (post.name, post.pos, post.size) == ("post", (0.4, 0.24, 0.5), (0.05, 0.05, 0.5))
    # euler [0, 0, 0.35]: a turn of 0.35 rad about z
    assert post.quat == pytest.approx((np.cos(0.175), 0.0, 0.0, np.sin(0.175)))


# ---- collision geometry --------------------------------------------------------------------

NAMES = [j.name for j in load_rack_config(DEFAULT_CONFIG).joints]


def _plant(obstacles=()) -> MujocoPlant:
    cfg = load_rack_config(DEFAULT_CONFIG)
    return MujocoPlant(cfg.model, [JointSpec(j.name, 1e6, 0.0) for j in cfg.joints], obstacles)


def test_the_bare_arm_has_no_contact_in_any_pose_and_the_host_sees_none():
    plant = _plant()
    m = plant.model
    for g1 in range(m.ngeom):  # no geom pair of the bare model passes MuJoCo's contact filter
        for g2 in range(g1 + 1, m.ngeom):
            assert not (m.geom_contype[g1] & m.geom_conaffinity[g2]
                        or m.geom_contype[g2] & m.geom_conaffinity[g1])
    links = [g for g in range(m.ngeom) if m.geom_bodyid[g] >= 2]  # column and beyond
    assert len(links) == 6 and all(m.geom_contype[g] == 1 for g in links)
    host = ArmModel(CONFIGS / "stanford_arm.xml", NAMES)
    lo, hi = m.jnt_range[:, 0], m.jnt_range[:, 1]
    rng = np.random.default_rng(7)
    for _ in range(300):
        q = rng.uniform(lo, hi)
        plant.set_qpos(q)
        host.inverse(q, rng.normal(size=6), rng.normal(size=6))
        assert plant.data.ncon == 0 and host.data.ncon == 0


def test_the_post_is_a_static_box_where_the_config_puts_it():
    plant = _plant(load_rack_config(OBSTACLE_CONFIG).obstacles)
    m = plant.model
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "post")
    assert g >= 0 and m.geom_bodyid[g] == 0 and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
    assert m.geom_pos[g] == pytest.approx([0.4, 0.24, 0.5])
    assert m.geom_size[g] == pytest.approx([0.05, 0.05, 0.5])
    # class "obstacle": touches links only, and its stiff contact parameters win the pair's mix
    assert (m.geom_contype[g], m.geom_conaffinity[g], m.geom_priority[g]) == (0, 1, 1)
    assert m.geom_solref[g] == pytest.approx([0.004, 1.0])
    assert plant.data.ncon == 0  # clear of the arm in the initial pose
    assert m.nbody == _plant().model.nbody and m.nv == 6  # the arm itself unchanged


def test_the_boom_first_touches_the_post_at_the_contact_angle():
    plant = _plant(load_rack_config(OBSTACLE_CONFIG).obstacles)
    lo, hi = 0.0, GOAL
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        plant.set_qpos([mid, 0, 0, 0, 0, 0])
        lo, hi = (lo, mid) if plant.data.ncon else (mid, hi)
    assert hi == pytest.approx(CONTACT, abs=2e-5)
    plant.set_qpos([hi, 0, 0, 0, 0, 0])
    assert {(a, b) for a, b, _ in contacts(plant.model, plant.data)} == {("post", "boom")}
    for q1 in np.linspace(-GOAL, CONTACT - 0.002, 200):  # nothing touches on the way there
        plant.set_qpos([q1, 0, 0, 0, 0, 0])
        assert plant.data.ncon == 0


def test_an_obstacle_overlapping_the_initial_pose_is_refused(tmp_path):
    cfg = load_rack_config(_config_with(
        tmp_path, "obstacles: [{name: block, pos: [0.3, 0, 0.75], size: [0.1, 0.1, 0.1]}]"))
    with pytest.raises(ValueError, match=r"^.*stanford_arm\.xml: block and boom overlap by "
                                         r"\d+\.\d mm in the initial pose$"):
        _plant(cfg.obstacles)


# ---- the guarded move on the rack ----------------------------------------------------------

class GridStreamer(CspStreamer):
    """The demo's CSP master with its SYNCs on an exact grid, as a real master's timer: the
    demo's ``cycle`` lets a full period pass after its frames, so its SYNC period grows by the
    frames' time and the rack (one SYNC period of ticks per SYNC) drifts behind the clock."""

    _next_ns: int | None = None

    def cycle(self, targets) -> None:
        wire = self.arm.wire
        if self._next_ns is None:
            self._next_ns = wire.now_ns
        for n, q, cpu, pad in zip(self.nodes, targets, self.cpu, self._rpdo2_pad, strict=True):
            self.send(0x300 + n.id, struct.pack("<i", round(q * cpu)) + pad)
        self.send(0x080, b"")
        self._next_ns += self.sync_us * 1000
        wire.run_until(self._next_ns)


@dataclass
class GuardedRun:
    free_torque: float  # N m: the largest |0x6077| on the way, moving freely (0.05..0.30 rad)
    peak_torque: float  # N m: the largest |0x6077| until the monitor tripped
    trip_position: float | None  # rad: where the monitor tripped (None: never)
    final_position: float
    final_torque: float  # N m, 0x6077 by TPDO at the end
    permille_by_sdo: int  # 0x6077 read by SDO at the end
    drive_torque: float  # N m: what the drive model commands at the end
    actuator_force: float  # N m: the plant's motor at the end
    state: State
    error_code: int
    touched: bool  # the plant had a contact at some SYNC
    touching: bool  # ... at the end


def _trapezoid(x: float, v: float, goal: float) -> tuple[float, float]:
    """One SYNC period of a trapezoidal profile from x at speed |v| (towards goal, or 0)
    onto goal: accelerate, cruise at SPEED, decelerate to rest on it."""
    d = goal - x
    v = min(SPEED, abs(v) + ACCEL * SYNC_S, (2 * ACCEL * abs(d)) ** 0.5)
    step = min(v * SYNC_S, abs(d))
    return x + (step if d >= 0 else -step), v


def guarded_move(monkeypatch, config, guard: float | None) -> GuardedRun:
    """A host's guarded move of j1_waist towards GOAL in CSP on the embedded rack: the others
    hold; the waist's torque 0x6077 comes back by TPDO2 (0x281, with 0x606C) at each SYNC, and
    once it exceeds ``guard`` the host stops and backs off 0.01 rad from where the joint is."""
    with EmbeddedArm(config) as arm:
        host = GridStreamer(arm, round(SYNC_S * 1e6))
        permille: dict[int, int] = {}
        arm.host_bus.add_listener(lambda m: permille.__setitem__(
            1, struct.unpack("<ih", bytes(m.data))[1]) if m.arbitration_id == 0x281 else None)
        waist = host.nodes[0]
        waist.sdo[0x1801][1].raw = 0x281  # enable TPDO2: 0x606C velocity, 0x6077 torque
        rated = waist.sdo[0x6076].raw / 1e6  # N m per unit of 0x6077 (0x6076 is in mN m)
        host.enable_csp()
        hold = list(arm.plant.qpos)
        for _ in range(10):  # the brakes open
            host.cycle(hold)
        target, v, goal, trip, free, peak, touched = hold[0], 0.0, GOAL, None, 0.0, 0.0, False
        for _ in range(round((GOAL - hold[0]) / (SPEED * SYNC_S)) + 150):
            target, v = _trapezoid(target, v, goal)
            host.cycle([target, *hold[1:]])
            q, tau = host.measured()[0], permille.get(1, 0) * rated
            touched |= bool(arm.plant.data.ncon)
            if trip is None:
                peak = max(peak, abs(tau))
                if 0.05 < q < 0.30:
                    free = max(free, abs(tau))
                if guard is not None and abs(tau) > guard:  # stop where it is, then back off
                    trip, target, v, goal = q, q, 0.0, q - 0.01
        node = arm.nodes[0]
        return GuardedRun(free, peak, trip, float(arm.plant.qpos[0]), permille[1] * rated,
                          waist.sdo[0x6077].raw, node.drive.torque,
                          float(arm.plant.data.actuator_force[0]), node.drive.sm.state,
                          node.drive.error_code, touched, bool(arm.plant.data.ncon))


def test_a_guarded_move_stops_on_the_post_when_the_waist_torque_rises(monkeypatch):
    run = guarded_move(monkeypatch, OBSTACLE_CONFIG, GUARD)
    # free motion: Coulomb friction 1 N m + damping 2 N m s x 0.2 rad/s (plus the ramp's start)
    assert 1.0 < run.free_torque < 3.0
    assert run.trip_position == pytest.approx(CONTACT, abs=0.001)  # stopped at the post
    assert run.peak_torque > 15 * run.free_torque
    # backed off: clear of the post, torque back to free-motion size, still enabled
    assert run.final_position == pytest.approx(run.trip_position - 0.01, abs=0.001)
    assert run.touched and not run.touching and abs(run.final_torque) < 3.0
    assert run.state == State.OPERATION_ENABLED and run.error_code == 0
    # 0x6077 is the torque the drive commands, in per mille of the rated torque 0x6076
    # (commissioned as max_torque / 3 = 50 N m): the plant's motor applies exactly that
    rated = load_rack_config(OBSTACLE_CONFIG).joints[0].max_torque / 3.0
    assert run.permille_by_sdo == round(run.drive_torque / rated * 1000)
    assert run.actuator_force == pytest.approx(run.drive_torque)


def test_without_a_torque_monitor_the_drive_saturates_then_faults_on_following_error(
        monkeypatch):
    run = guarded_move(monkeypatch, OBSTACLE_CONFIG, None)
    assert run.peak_torque == pytest.approx(150.0)  # 0x6077 = 3000 per mille of 50 N m
    assert run.final_position == pytest.approx(CONTACT, abs=0.0005)  # held by the post
    assert run.touched
    assert run.state == State.FAULT and run.error_code == EMCY_FOLLOWING_ERROR


def test_without_the_obstacle_the_same_move_reaches_the_goal(monkeypatch):
    run = guarded_move(monkeypatch, DEFAULT_CONFIG, GUARD)
    assert run.trip_position is None and run.peak_torque < 6.0  # the ramps: J x 1 rad/s^2
    assert run.final_position == pytest.approx(GOAL, abs=0.002)
    assert run.state == State.OPERATION_ENABLED and not run.touched

