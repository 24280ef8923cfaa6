"""The fault campaign: one move, one fault injected mid-move, and what the whole system did.

Each case runs the embedded default (host master + rack, in virtual time, deterministic) with
the same six-joint, two-segment move in CSP or in segment mode, injects one fault 0.5 s into
the move (the brakes are open, every joint moving), lets the host react as it would in a
program (``MotionRuntime.wait``, then ``shutdown`` on every way out), and measures from the
plant and the wire:

* the outcome: the device's final status per joint and the cause the host named;
* reaction times in SYNC periods from the fault: until the host's device left RUNNING
  (``detected``), and until every joint's brake was closed and stayed closed (``braked``);
* how far each joint moved after the fault and after its brake closed (an arm that falls
  shows here: ``drift``);
* that the host neither hung nor raised, and that every brake is closed at the end.

A fault is data: a name, the mode(s) it applies to, and an ``inject`` callable that acts on the
running case. ``bench/fault_campaign.py`` prints the table (the README's); each row is also a
test (tests/test_fault_campaign.py), so the table cannot drift from the code.
"""

from __future__ import annotations

import contextlib
import random
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from hal_hil.embedded import CONFIGS, EmbeddedRobot
from hal_hil.motion import (
    ERROR,
    RUNNING,
    STARTED,
    STOPPED,
    TERMINATED,
    MotionRuntime,
    MoveError,
    go_from_here,
)
from hal_hil.trajectory import GoTable, Via

OFFSETS = [[0.3, 0.2, 0.1, 0.4, -0.3, 0.5], [0.6, 0.4, 0.25, 0.8, -0.6, 1.0]]
SEGMENT_MS = 800
FAULT_AT_S = 0.5  # into the move: every joint is moving, every brake open
AFTER_S = 2.0  # the host gets this long past the fault for the device to end
SETTLE_S = 0.5  # observed after the host's shutdown: does anything still move?
DRIFT_LIMIT = 0.002  # rad or m after a brake closed: more is a falling arm


@dataclass
class Case:
    """The running system a fault acts on."""

    robot: EmbeddedRobot
    rt: MotionRuntime
    rng: random.Random
    notes: dict = field(default_factory=dict)  # what the injection counted (frames dropped)
    host_dead: bool = False
    others: list = field(default_factory=list)  # bus connections the injection opened

    @property
    def wire(self):
        return self.robot.arm.wire

    def loss(self, p: float) -> Callable[[], bool]:
        """A seeded coin that comes up "lost" with probability ``p``, counting the losses in
        ``notes["dropped"]``."""
        self.notes["dropped"] = 0

        def lost() -> bool:
            if self.rng.random() < p:
                self.notes["dropped"] += 1
                return True
            return False

        return lost

    def node(self, node_id: int):
        return self.robot.arm.nodes[node_id - 1]

    def foreign_bus(self) -> can.BusABC:
        """A further bus connection on the same wire (another controller)."""
        from sim_bridge.inproc_bus import InProcessBus

        bus = InProcessBus(self.robot.arm.channel_name, bitrate=self.wire.bitrate)
        self.others.append(bus)
        return bus


@dataclass(frozen=True)
class Fault:
    name: str
    what: str  # one line for the table
    inject: Callable[[Case], None]
    rack: str = "stanford_arm.yaml"
    move: str = "arm"  # "arm": the six-joint move; "waist_into_post": j1 alone to 0.6 rad
    node: int | None = None  # the node the fault hits, if one: its joint's travel is reported
    # the fault's time is when the plant first has a contact (a collision), not the injection
    from_contact: bool = False
    # what the run must end with: a regex on "completed" (every joint TERMINATED) or else on
    # the cause the host named; host_dies (no host left to name one) on the drives' EMCYs
    expect: str = ""


# ---- injections ----------------------------------------------------------------------------

def drop_at_host(p: float) -> Callable[[Case], None]:
    def inject(case: Case) -> None:
        bus = case.robot.arm.host_bus
        deliver, lost = bus._deliver, case.loss(p)

        def lossy(msg: can.Message) -> None:
            if not lost():
                deliver(msg)

        bus._deliver = lossy
    return inject


def drop_at_drive(node_id: int, p: float) -> Callable[[Case], None]:
    """Each frame to node ``node_id`` lost with probability ``p`` (the rack hands SYNC to its
    drives apart from other frames: a lost SYNC is neither latched nor answered)."""
    def inject(case: Case) -> None:
        case.robot.arm.rack.receive_faults[node_id] = case.loss(p)
    return inject


def drop_ids(can_id: int, count: int) -> Callable[[Case], None]:
    def inject(case: Case) -> None:
        from sim_bridge.inproc_bus import FaultRule

        case.wire.faults.append(FaultRule("drop", can_id=can_id, count=count))
    return inject


def bus_errors(p: float) -> Callable[[Case], None]:
    """Each transmission hit by a detected error (a CRC error every node sees) with
    probability ``p``: error frames, error counters, and CAN's own retransmission."""
    def inject(case: Case) -> None:
        from sim_bridge.inproc_bus import FaultRule

        case.wire.faults.append(FaultRule("error", count=10**9,
                                          predicate=lambda m: case.rng.random() < p))
    return inject


def error_burst(ms: float) -> Callable[[Case], None]:
    """Every frame on the wire hit for ``ms`` (a loose connector, a welder nearby)."""
    def inject(case: Case) -> None:
        from sim_bridge.inproc_bus import FaultRule

        case.wire.faults.append(FaultRule.burst(case.wire.now_ns, round(ms * 1e6)))
    return inject


def power_loss(node_id: int, off_s: float) -> Callable[[Case], None]:
    def inject(case: Case) -> None:
        node = case.node(node_id)
        node.power_off()
        case.wire.call_at(case.wire.now_ns + round(off_s * 1e9), node.power_on)
    return inject


def host_dies(case: Case) -> None:
    """The host process is gone: no SYNC, no heartbeat, nothing it would have sent, and no
    stop on its way out (a killed process runs no clean-up)."""
    master = case.robot.master
    for cancel in master._cancels:
        cancel()
    master._cancels.clear()
    master.closed = True  # nothing of the host's may run any more
    master.running = False
    master._unlisten()
    case.robot.arm.host_bus.shutdown()
    case.host_dead = True


def stuck_in_fault(node_id: int, code: int = 0x5530) -> Callable[[Case], None]:
    """The drive faults and keeps the cause (0x2700, the simulation's persistent fault): a
    fault reset is refused."""
    def inject(case: Case) -> None:
        drive = case.node(node_id).drive
        drive.simulated_fault = code
        drive.raise_fault(code)
    return inject


def emcy_storm(node_id: int, rate_hz: float, seconds: float) -> Callable[[Case], None]:
    """Node ``node_id``'s EMCY COB-ID babbles (a manufacturer code, register 0x81) at
    ``rate_hz`` for ``seconds``, as a node stuck re-sending its EMCY would."""
    def inject(case: Case) -> None:
        bus = case.foreign_bus()
        period = round(1e9 / rate_hz)
        n = int(rate_hz * seconds)
        frame = bytes((0x00, 0xFF, 0x81, 0, 0, 0, 0, 0))
        case.notes["emcy_sent"] = 0

        def send(i: int) -> None:
            try:
                bus.send(can.Message(arbitration_id=0x80 + node_id, data=frame,
                                     is_extended_id=False))
                case.notes["emcy_sent"] += 1
            except can.CanError:
                pass  # its transmit queue is full: the bus is saturated
            if i + 1 < n:
                case.wire.call_at(case.wire.now_ns + period, lambda: send(i + 1))

        send(0)
    return inject


def nothing(case: Case) -> None:
    """No fault: the baseline row."""


FAULTS: tuple[Fault, ...] = (
    Fault("none", "no fault (baseline)", nothing, expect="^completed$"),
    *(Fault(f"drop_host_{p}", f"{p}% of frames dropped at the host's receiver",
            drop_at_host(p / 100), expect="^completed$") for p in (1, 5, 10)),
    # two SYNCs in a row lost at the drive are its SYNC monitor's 2 x 0x1006 (EMCY 0xFF10)
    *(Fault(f"drop_drive_{p}", f"{p}% of frames dropped at node 3's receiver",
            drop_at_drive(3, p / 100), node=3,
            expect="^completed$" if p == 1 else "^completed$|^EMCY 0xFF10 from j3_boom")
      for p in (1, 5, 10)),
    Fault("bus_errors_1", "1% of transmissions hit by a detected (CRC) error, retransmitted",
          bus_errors(0.01), expect="^completed$"),
    Fault("bus_errors_5", "5% of transmissions hit by a detected (CRC) error, retransmitted",
          bus_errors(0.05), expect="^completed$"),
    Fault("error_burst", "a 50 ms burst of bus errors (every frame hit)", error_burst(50),
          expect=r"^EMCY 0x(8140|FF10) from"),
    Fault("heartbeat_lost", "node 4's heartbeat lost for good (its 0x704 frames dropped)",
          drop_ids(0x704, 10**9), node=4, expect=r"^j4_wrist_roll lost"),
    Fault("sync_lost_3", "SYNC lost for 3 periods", drop_ids(0x080, 3),
          expect=r"^EMCY 0xFF10 from"),
    Fault("sync_lost", "SYNC lost for good", drop_ids(0x080, 10**9),
          expect=r"^EMCY 0xFF10 from"),
    Fault("power_loss", "node 2 (shoulder, carries the boom) loses power for 0.2 s",
          power_loss(2, 0.2), node=2, expect=r"^j2_shoulder lost"),
    Fault("host_dies", "the host process dies (silent: no SYNC, heartbeat or stop)",
          host_dies, expect="0xFF10"),
    Fault("stuck_fault", "node 5 faults and refuses fault reset", stuck_in_fault(5), node=5,
          expect=r"^EMCY 0x5530 from j5_wrist_pitch"),
    Fault("following_error", "the waist runs into a post (no monitor): following error",
          nothing, rack="stanford_arm_obstacle.yaml", move="waist_into_post", node=1,
          from_contact=True, expect=r"^EMCY 0x8611 from j1_waist"),
    Fault("emcy_storm", "node 6's EMCY COB-ID at 2 kHz for 0.5 s", emcy_storm(6, 2000, 0.5),
          node=6, expect=r"^EMCY 0xFF00 from j6_tool_roll"),
)


# ---- running a case ------------------------------------------------------------------------

@dataclass
class Outcome:
    fault: str
    mode: str
    status: dict[str, str]  # joint -> final status names
    cause: str | None  # what the host named (device.stopped_by, then any failures)
    detected_periods: int | None  # fault -> the device left RUNNING
    braked_periods: int | None  # fault -> every brake closed and staying closed
    travel: dict[str, float]  # joint -> |q(end) - q(fault)|, rad or m
    drift: dict[str, float]  # joint -> the most it moved while its brake was closed
    brakes_closed: bool  # every brake closed at the end (in the plant, not the drives' word)
    drive_states: dict[int, str]  # node -> its CiA 402 state at the end
    emcy: dict[int, list[str]]  # node -> the EMCY codes it sent after the fault, in order
    host_error: str | None  # an exception that escaped the host (a bug), else None
    unconfirmed: list[str]  # what the host's shutdown could not confirm stopped
    node: int | None
    t_fault_s: float  # virtual time of the fault (bus time, as in the candump log)
    sim_s: float
    notes: dict

    @property
    def completed(self) -> bool:
        return all(s == "STARTED|TERMINATED" for s in self.status.values())

    @property
    def verdict_text(self) -> str:
        """What ``Fault.expect`` is matched against."""
        if self.completed:
            return "completed"
        if self.cause is None:  # no host to name it: what the drives said
            return " ".join(sorted({c for codes in self.emcy.values() for c in codes}))
        return self.cause

    def row(self) -> dict:
        faulted = None if self.node is None else list(self.travel.values())[self.node - 1]
        return {"fault": self.fault, "mode": self.mode,
                "outcome": "completed" if self.completed else _summary(self.status),
                "cause": self.cause, "detected_periods": self.detected_periods,
                "braked_periods": self.braked_periods,
                "max_travel_after_fault": round(max(self.travel.values()), 4),
                "faulted_joint_travel": None if faulted is None else round(faulted, 4),
                "max_drift_braked": round(max(self.drift.values()), 5),
                "brakes_closed": self.brakes_closed, "drive_states": self.drive_states,
                "emcy": {n: c for n, c in self.emcy.items() if c},
                "host_error": self.host_error, "unconfirmed": self.unconfirmed, **self.notes}


def _summary(status: dict[str, str]) -> str:
    kinds = sorted(set(status.values()))
    return ", ".join(f"{k} x{sum(v == k for v in status.values())}" for k in kinds)


STATUS_NAMES = {STARTED: "STARTED", RUNNING: "RUNNING", TERMINATED: "TERMINATED",
                ERROR: "ERROR", STOPPED: "STOPPED"}


def _names(bits: int) -> str:
    return "|".join(n for b, n in STATUS_NAMES.items() if bits & b) or "0"


def _robot_yaml(folder: Path, mode: str) -> Path:
    text = (CONFIGS / "robot.yaml").read_text()
    if mode != "csp":
        text = text.replace("mode: csp", f"mode: {mode}")
    p = folder / "robot.yaml"
    p.write_text(text)
    for name in ("servo_drive.eds", "stanford_arm.xml"):
        shutil.copy(CONFIGS / name, folder / name)
    return p


def _go(fault: Fault, start: list[float]) -> tuple[GoTable, int]:
    if fault.move == "waist_into_post":
        goal = list(start)
        goal[0] = 0.6
        return GoTable(tuple(start), (Via(tuple(goal), 1500),)), 0b1
    return go_from_here(start, OFFSETS, SEGMENT_MS), 0b111111


def run_case(fault: Fault, mode: str, seed: int = 0, candump: str | Path | None = None
             ) -> Outcome:
    """Run one fault on one mode; never raises for what the system under test does."""
    with tempfile.TemporaryDirectory() as tmp:
        robot_path = _robot_yaml(Path(tmp), mode)
        with EmbeddedRobot(robot_path, rack=CONFIGS / fault.rack, candump=candump) as robot:
            return _run(robot, fault, mode, seed)


@dataclass
class _Sample:
    t_ns: int
    device_done: bool
    brakes: list[bool]
    q: np.ndarray
    contact: bool


def _run(robot: EmbeddedRobot, fault: Fault, mode: str, seed: int) -> Outcome:
    arm, wire = robot.arm, robot.arm.wire
    period_ns = robot.config.sync_period_us * 1000
    rt = MotionRuntime.running(robot.master)
    go, mask = _go(fault, rt.positions())
    device = rt.start_move(rt.prepare_move(go), mask)
    case = Case(robot, rt, random.Random(seed))
    samples: list[_Sample] = []
    emcy: dict[int, list[str]] = {n.id: [] for n in arm.nodes}

    def sample() -> None:
        samples.append(_Sample(wire.now_ns, device.finished or device.stopped_by is not None,
                               [bool(b) for b in arm.plant.brakes],  # the plant's: the truth
                               arm.plant.qpos.copy(),
                               fault.from_contact and arm.plant.data.ncon > 0))

    def heard(msg: can.Message) -> None:
        node = msg.arbitration_id - 0x80
        if node in emcy and len(msg.data) == 8:
            code = f"0x{msg.data[0] | msg.data[1] << 8:04X}"
            if not emcy[node] or emcy[node][-1] != code:  # a storm is one entry per run
                emcy[node].append(code)

    robot.clock.sleep(FAULT_AT_S)
    t_fault = wire.now_ns
    wire.monitors.append(heard)
    cancel = wire.call_every(period_ns // 10, sample, start_ns=t_fault)
    host_error = None
    unconfirmed: list[str] = []
    try:
        fault.inject(case)
        if case.host_dead:
            wire.run_for(AFTER_S + SETTLE_S)
        else:
            with contextlib.suppress(MoveError):  # never finished: its status says so
                rt.wait(device, AFTER_S + sum(v.duration_ms for v in go.vias) * 1e-3)
            case.notes["cause"] = device.stopped_by  # before shutdown names itself
            unconfirmed = rt.shutdown()
            robot.clock.sleep(SETTLE_S)
    except Exception as exc:  # the host must not raise for a fault of the system: a bug
        host_error = f"{type(exc).__name__}: {exc}"
        if not case.host_dead:
            try:
                unconfirmed = rt.shutdown()
            except Exception as exc2:
                host_error += f"; shutdown: {type(exc2).__name__}: {exc2}"
        wire.run_for(SETTLE_S)
    cancel()
    sample()
    wire.monitors.remove(heard)
    for bus in case.others:
        bus.shutdown()
    if fault.from_contact:
        t_fault = next((x.t_ns for x in samples if x.contact), t_fault)
    return _measure(robot, fault, mode, device, samples, t_fault, period_ns, host_error,
                    unconfirmed, case, emcy)


def _measure(robot: EmbeddedRobot, fault: Fault, mode: str, device, samples: list[_Sample],
             t_fault: int, period_ns: int, host_error: str | None, unconfirmed: list[str],
             case: Case, emcy: dict[int, list[str]]) -> Outcome:
    from hal_hil import cia402

    names = [j.name for j in robot.config.joints]
    after = [x for x in samples if x.t_ns >= t_fault]
    detected = next((x.t_ns for x in after if x.device_done), None)
    braked = None  # the start of the last run of samples with every brake closed
    for x in reversed(after):
        if not all(x.brakes):
            break
        braked = x.t_ns
    travel = {n: float(abs(after[-1].q[i] - after[0].q[i])) for i, n in enumerate(names)}
    drift = {}
    for i, n in enumerate(names):
        worst, since = 0.0, None
        for x in samples:
            if x.brakes[i]:
                since = x.q[i] if since is None else since
                worst = max(worst, abs(x.q[i] - since))
            else:
                since = None
        drift[n] = float(worst)
    status = {d.link.cfg.name: _names(d.status) for d in device.drivers}
    cause = case.notes.pop("cause", device.stopped_by)
    if device.failures:
        cause = f"{cause}; " + "; ".join(f"{k}: {v}" for k, v in device.failures.items())
    states = {n.id: cia402.describe(n.drive.statusword).split(" (")[0] if n.powered
              else "off" for n in robot.arm.nodes}

    def periods(t: int | None) -> int | None:
        return None if t is None else -(-(t - t_fault) // period_ns)

    return Outcome(fault.name, mode, status, cause, periods(detected), periods(braked),
                   travel, drift, all(samples[-1].brakes), states, emcy, host_error,
                   unconfirmed, fault.node, t_fault * 1e-9, round(robot.arm.wire.now_ns * 1e-9, 3),
                   dict(case.notes))
