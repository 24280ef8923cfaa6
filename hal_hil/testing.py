"""hal-hil's pytest plugin (registered by entry point: installing hal-hil gives it to a project's
tests) and the test kit behind it: candump logs as the contract between simulation, real
drives and tests (docs/testing.md).

* Fixtures: ``hal_hil_embedded`` starts the embedded system (rack + host, virtual time, one
  in-process channel per system, so tests are safe under pytest-xdist); ``hal_hil_bus``
  attaches to ``--hal-hil-interface/--hal-hil-channel`` (hal-sim on vcan, real drives);
  ``hal_hil_golden`` compares a log with a golden one (``--hal-hil-bless`` rewrites it).
* Every embedded system's bus goes to a candump log in the test's tmp_path; when the test
  fails, the log is copied to ``--hal-hil-logs`` (default ``hal-hil-logs/``) and named in the
  report.
* :class:`CandumpLog`: a log decoded (hal_hil.decode) with assertions: a CiA 402 state reached
  by a node within N SYNC periods, an SDO write seen, no EMCY, events in an order, a joint within
  a tolerance at a time.
* :func:`replay_into_host` / :func:`replay_into_rack`: a recorded log's drive frames played as
  the drives to a host running the same program, or its master's frames played as the master
  into the rack, timed as recorded; the frames that come back are compared with the recorded
  ones, timestamps aside.
"""

from __future__ import annotations

import difflib
import re
import shutil
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import pytest

from hal_hil.cia402 import State
from hal_hil.decode import Decoder, Event, decode_file, decode_frames
from hal_hil.socket_buffer import deepen_receive_buffer

Frame = tuple[float, int, bytes]  # (timestamp, COB-ID, data)
_MASTER_FUNCTIONS = {0x0, 0x1, 0x4, 0x6, 0x8, 0xA, 0xC}  # NMT, SYNC, RPDO1-4, SDO request


def sent_by_master(can_id: int, master_id: int = 0x7F) -> bool:
    """CiA 301's pre-defined connection set: which side sends a COB-ID. 0x080 is SYNC (the
    master) but 0x081-0x0FF are the drives' EMCY; 0x700 + the master's id its heartbeat."""
    if can_id == 0x700 + master_id:
        return True
    if 0x081 <= can_id <= 0x0FF:
        return False
    return can_id >> 7 in _MASTER_FUNCTIONS


def read_frames(path: str | Path) -> list[Frame]:
    """A candump -L log's frames (python-can's reader)."""
    return [(m.timestamp, m.arbitration_id, bytes(m.data))
            for m in can.CanutilsLogReader(str(path)) if not m.is_error_frame]


class CandumpLog:
    """A log, decoded once, with assertions over its events (messages name what was seen)."""

    def __init__(self, path: str | Path, eds: dict[int, str | Path] | None = None) -> None:
        self.path = Path(path)
        self.events: list[Event] = list(decode_file(self.path, eds=eds))
        self.frames = read_frames(self.path)
        self.syncs = [e.timestamp for e in self.events if e.kind == "sync"]

    def of(self, kind: str, node: int | None = None) -> list[Event]:
        return [e for e in self.events if e.kind == kind and (node is None or e.node == node)]

    def states(self, node: int) -> list[tuple[float, State]]:
        return [(e.timestamp, State(e.fields["to"])) for e in self.of("state", node)]

    def assert_state_reached(self, node: int, state: State | str, within_syncs: int,
                             after: float = 0.0) -> float:
        """``node`` reports ``state`` no more than ``within_syncs`` SYNC periods after time
        ``after`` (counted in the log's own SYNCs); returns when."""
        want = state if isinstance(state, State) else State(state)
        later = [t for t in self.syncs if t > after]
        limit = later[within_syncs - 1] if len(later) >= within_syncs else float("inf")
        for t, s in self.states(node):
            if t >= after and s is want:
                if t > limit:
                    break
                return t
        seen = ", ".join(f"{s.value} at {t:.6f}" for t, s in self.states(node) if t >= after)
        raise AssertionError(f"{self.path.name}: node {node} did not reach {want.value} within "
                             f"{within_syncs} SYNCs after {after:.6f} (seen: {seen or 'none'})")

    def assert_sdo_write(self, node: int, index: int, sub: int | None = None,
                         value: Any = None) -> Event:
        """A completed SDO download of ``index`` (and ``sub``, ``value``) to ``node``."""
        for e in self.of("sdo", node):
            f = e.fields
            if f.get("index") == index and f.get("service") == "write" \
                    and f.get("step") == "done" and (sub is None or f.get("sub") == sub) \
                    and (value is None or f.get("value") == value):
                return e
        writes = [e.text for e in self.of("sdo", node) if e.fields.get("index") == index]
        raise AssertionError(f"{self.path.name}: no SDO write of 0x{index:04X}"
                             + (f":{sub:02X}" if sub is not None else "")
                             + (f" = {value!r}" if value is not None else "")
                             + f" to node {node} (seen: {writes or 'none'})")

    def assert_no_emcy(self, nodes: Iterable[int] | None = None,
                       allow: Sequence[int] = (0x0000,)) -> None:
        """No EMCY other than ``allow`` (error reset by default) from ``nodes`` (all)."""
        wanted = None if nodes is None else set(nodes)
        bad = [e for e in self.of("emcy") if (wanted is None or e.node in wanted)
               and e.fields.get("code") not in allow]
        if bad:
            raise AssertionError(f"{self.path.name}: EMCY: " + "; ".join(
                f"line {e.line}: {e.text}" for e in bad[:5]))

    def assert_in_order(self, *patterns: str) -> list[Event]:
        """Events whose text matches each regular expression, in this order."""
        found, start = [], 0
        for pat in patterns:
            rx = re.compile(pat)
            for i in range(start, len(self.events)):
                if rx.search(self.events[i].text):
                    found.append(self.events[i])
                    start = i + 1
                    break
            else:
                raise AssertionError(f"{self.path.name}: no event matching {pat!r} after "
                                     + (f"line {found[-1].line}" if found else "the start"))
        return found


def joint_position(log: CandumpLog, node: int, t: float, counts_per_unit: float) -> float:
    """A joint's position actual value (0x6064) last reported at or before ``t``, in SI units."""
    last = None
    for e in log.of("pdo", node):
        if e.timestamp is not None and e.timestamp > t:
            break
        v = e.fields.get("values", {}).get("0x6064:00")
        if v is not None:
            last = v
    if last is None:
        raise AssertionError(f"{log.path.name}: node {node} reported no position by {t:.6f}")
    return last / counts_per_unit


def assert_joint_at(log: CandumpLog, node: int, t: float, expected: float, tol: float,
                    counts_per_unit: float) -> None:
    got = joint_position(log, node, t, counts_per_unit)
    if abs(got - expected) > tol:
        raise AssertionError(f"{log.path.name}: node {node} at {got:.6f} at t = {t:.6f}, "
                             f"expected {expected:.6f} +- {tol:g}")


# ---- golden logs ---------------------------------------------------------------------------------
def _decoded_lines(frames: Sequence[Frame]) -> list[str]:
    msgs = [can.Message(timestamp=t, arbitration_id=i, data=d, is_extended_id=False)
            for t, i, d in frames]
    return [f"{e.kind:9} {e.text}" for e in decode_frames(msgs, Decoder())]


def compare_frames(got: Sequence[Frame], want: Sequence[Frame],
                   time_tolerance: float | None = None) -> str | None:
    """None when equal (COB-ID and data in order; timestamps within ``time_tolerance`` when
    given, else ignored); else a decoded unified diff."""
    same = len(got) == len(want) and all(
        g[1:] == w[1:] and (time_tolerance is None or abs(g[0] - w[0]) <= time_tolerance)
        for g, w in zip(got, want, strict=True))
    if same:
        return None
    diff = difflib.unified_diff(_decoded_lines(want), _decoded_lines(got), "expected", "got",
                                lineterm="", n=2)
    lines = list(diff)
    if not lines and time_tolerance is not None:
        k = next(i for i, (g, w) in enumerate(zip(got, want, strict=True))
                 if abs(g[0] - w[0]) > time_tolerance)
        return f"frame {k + 1}: at {got[k][0]:.6f}, expected {want[k][0]:.6f}"
    return "\n".join(lines[:80]) + ("\n..." if len(lines) > 80 else "")


def assert_golden(log: str | Path, golden: str | Path, bless: bool = False,
                  time_tolerance: float | None = None) -> None:
    """The log's frames equal the golden log's (see :func:`compare_frames`); ``bless``
    (``--hal-hil-bless``) writes the golden log from this one instead."""
    log, golden = Path(log), Path(golden)
    if bless or not golden.exists():
        golden.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(log, golden)
        if not bless:
            pytest.fail(f"golden log {golden} did not exist: written from this run; check it "
                        "and commit it", pytrace=False)
        return
    diff = compare_frames(read_frames(log), read_frames(golden), time_tolerance)
    if diff is not None:
        raise AssertionError(f"{log.name} differs from golden {golden} (re-bless with "
                             f"--hal-hil-bless):\n{diff}")


# ---- the embedded system --------------------------------------------------------------
@dataclass
class Embedded:
    """Rack + host in virtual time, its bus logged to ``log_path``; ``run`` a program."""

    robot: Any  # hal_hil.embedded.EmbeddedRobot
    motion: Any  # hal_hil.motion.MotionRuntime
    log_path: Path
    printed: list[str] = field(default_factory=list)

    def run(self, program: str | Path, timeout_s: float = 120.0):
        """Compile (a path, or program text) and run; returns the ProgramRuntime."""
        from hal_hil.language import compile_file, compile_program, robot_parts
        from hal_hil.runtime.program import ProgramRuntime

        cfg = self.robot.config
        code = compile_file(program, cfg.joints, **robot_parts(cfg)) if isinstance(
            program, Path) else compile_program(program, "<test>", cfg.joints,
                                                **robot_parts(cfg))
        pr = ProgramRuntime(code, self.motion, out=self.printed.append)
        pr.run(timeout_s)
        return pr

    def flush(self) -> None:
        cd = self.robot.arm.candump
        if cd is not None and not self.closed:
            cd.flush()

    def log(self, eds: dict[int, str | Path] | None = None) -> CandumpLog:
        """The log so far (flushed)."""
        self.flush()
        return CandumpLog(self.log_path, eds)

    closed: bool = False

    def close(self) -> None:
        if not self.closed:
            self.motion.shutdown()
            self.robot.close()
            self.closed = True


def start_embedded(log_path: Path, robot: str | Path | None = None,
                   rack: str | Path | None = None) -> Embedded:
    from hal_hil.embedded import CONFIGS, EmbeddedRobot
    from hal_hil.motion import MotionRuntime

    er = EmbeddedRobot(robot or CONFIGS / "robot.yaml", rack or CONFIGS / "stanford_arm.yaml",
                       candump=log_path)
    return Embedded(er, MotionRuntime.running(er.master), log_path)


# ---- replay ------------------------------------------------------------------------------------
def _message(can_id: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def _play(wire: Any, bus: can.BusABC, frames: Sequence[Frame]) -> None:
    """Send each frame so that it is delivered at its recorded time (the recorded timestamp is
    when the frame ended on the wire): started its own length earlier."""
    for t, can_id, data in frames:
        msg = _message(can_id, data)
        start = round(t * 1e9) - wire.frame_ns(msg)
        wire.call_at(max(0, start), lambda m=msg: bus.send(m))


def _play_drives(wire: Any, player: can.BusABC, frames: Sequence[Frame], master_id: int
                 ) -> Callable[[can.Message], None]:
    """The drives' frames timed as recorded, except SDO answers: each is sent once the host
    has sent as many requests to that node as came before it in the recording (an answer
    never comes before its question; the host's SDO client waits for it in no time). Returns
    the listener that releases them, for the player's bus."""
    asked: dict[int, int] = {}
    answers: dict[int, list[tuple[int, can.Message]]] = {}
    timed = []
    for f in frames:
        cid = f[1]
        if 0x601 <= cid <= 0x67F:
            asked[cid - 0x600] = asked.get(cid - 0x600, 0) + 1
        elif 0x581 <= cid <= 0x5FF:
            n = cid - 0x580
            answers.setdefault(n, []).append((asked.get(n, 0), _message(cid, f[2])))
        elif not sent_by_master(cid, master_id):
            timed.append(f)
    _play(wire, player, timed)
    sent: dict[int, int] = {}

    def heard(m: can.Message) -> None:
        cid = m.arbitration_id
        if 0x601 <= cid <= 0x67F:
            n = cid - 0x600
            sent[n] = sent.get(n, 0) + 1
            queue = answers.get(n, [])
            while queue and queue[0][0] <= sent[n]:
                player.send(queue.pop(0)[1])

    return heard


def replay_into_host(recorded: str | Path, program: str | Path,
                     robot: str | Path | None = None,
                     timeout_s: float = 120.0) -> tuple[list[Frame], list[Frame]]:
    """The recorded drives' frames played as the drives (no rack) to a host running
    ``program``; returns (the host's frames now, the host's frames recorded)."""
    from hal_hil.clock import VirtualClock
    from hal_hil.config import load_robot_config
    from hal_hil.embedded import CONFIGS
    from hal_hil.language import compile_file, robot_parts
    from hal_hil.master import Master
    from hal_hil.motion import MotionRuntime
    from hal_hil.runtime.program import ProgramRuntime

    frames = read_frames(recorded)
    cfg = load_robot_config(robot or CONFIGS / "robot.yaml")
    channel = f"replay-host-{id(frames)}"
    host_bus = can.Bus(interface="inproc", channel=channel, bitrate=cfg.bitrate)
    player = can.Bus(interface="inproc", channel=channel, bitrate=cfg.bitrate)
    wire = host_bus.wire
    seen: list[Frame] = []
    release = _play_drives(wire, player, frames, cfg.master_node_id)

    def heard(m: can.Message) -> None:
        seen.append((m.timestamp, m.arbitration_id, bytes(m.data)))
        release(m)

    player.add_listener(heard)
    try:
        with Master(cfg, host_bus, VirtualClock(wire)) as master, \
                MotionRuntime.running(master) as rt:
            ProgramRuntime(compile_file(program, cfg.joints, **robot_parts(cfg)), rt,
                           out=lambda s: None).run(
                timeout_s)
    finally:
        host_bus.shutdown()
        player.shutdown()
    return seen, [f for f in frames if sent_by_master(f[1], cfg.master_node_id)]


def replay_into_rack(recorded: str | Path, rack: str | Path | None = None,
                     master_id: int = 0x7F) -> tuple[list[Frame], list[Frame]]:
    """The recorded master's frames played as the master into the rack; returns (the drives'
    frames now, the drives' frames recorded), both from the end of the drives' self-test (the
    power-on boot-ups are sent before anything listens)."""
    from hal_hil.embedded import CONFIGS, EmbeddedRobot

    frames = read_frames(recorded)
    # powered at time 0 as in any embedded run: the drives boot as they did when recorded
    robot = EmbeddedRobot(rack=rack or CONFIGS / "stanford_arm.yaml", with_master=False)
    arm = robot.arm
    wire = arm.wire
    since = wire.now_ns * 1e-9  # the power-on boot-ups went out before anyone listened
    seen: list[Frame] = []
    arm.host_bus.add_listener(lambda m: seen.append((m.timestamp, m.arbitration_id,
                                                     bytes(m.data))))
    try:
        _play(wire, arm.host_bus, [f for f in frames if sent_by_master(f[1], master_id)])
        end = max((t for t, _, _ in frames), default=0.0)
        arm.run_for(end - wire.now_ns * 1e-9 + 1e-6)
    finally:
        robot.close()
    return seen, [f for f in frames if not sent_by_master(f[1], master_id) and f[0] > since]


# ---- the plugin -------------------------------------------------------------------------
def pytest_addoption(parser: pytest.Parser) -> None:
    g = parser.getgroup("hal-hil")
    g.addoption("--hal-hil-bless", action="store_true",
                help="write golden candump logs from this run instead of comparing")
    g.addoption("--hal-hil-logs", default="hal-hil-logs", metavar="DIR",
                help="where a failing test's candump logs are kept (default hal-hil-logs/)")
    g.addoption("--hal-hil-interface", default=None, help="hal_hil_bus: python-can interface")
    g.addoption("--hal-hil-channel", default=None, help="hal_hil_bus: channel (e.g. vcan0)")


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    report = yield
    logs = getattr(item, "_hal_hil_logs", [])
    if report.when == "call" and report.failed and logs:
        keep = Path(item.config.getoption("--hal-hil-logs"))
        keep.mkdir(parents=True, exist_ok=True)
        stem = re.sub(r"[^\w.-]+", "_", item.nodeid)
        for i, (p, flush) in enumerate(logs):
            flush()
            if Path(p).exists():
                dest = keep / f"{stem}{'-' + str(i) if i else ''}.log"
                shutil.copyfile(p, dest)
                report.sections.append(("hal-hil candump log", str(dest.resolve())))
    return report


@pytest.fixture
def hal_hil_embedded(request: pytest.FixtureRequest, tmp_path: Path
                     ) -> Callable[..., Embedded]:
    """``hal_hil_embedded(robot=None, rack=None)``: a started embedded system (booted, SYNC
    running), its bus logged in tmp_path; closed (every drive stopped) after the test."""
    systems: list[Embedded] = []
    request.node._hal_hil_logs = []

    def start(robot: str | Path | None = None, rack: str | Path | None = None) -> Embedded:
        log = tmp_path / f"candump-{len(systems)}.log"
        e = start_embedded(log, robot, rack)
        request.node._hal_hil_logs.append((log, e.flush))
        systems.append(e)
        return e

    yield start
    for e in systems:
        e.close()


@pytest.fixture
def hal_hil_bus(request: pytest.FixtureRequest) -> can.BusABC:
    """A python-can bus on ``--hal-hil-interface/--hal-hil-channel`` (skips without them)."""
    interface = request.config.getoption("--hal-hil-interface")
    channel = request.config.getoption("--hal-hil-channel")
    if not interface or not channel:
        pytest.skip("no --hal-hil-interface/--hal-hil-channel given")
    bus = can.Bus(interface=interface, channel=channel)
    deepen_receive_buffer(bus)  # a test process that stalls must not lose frames
    yield bus
    bus.shutdown()


@pytest.fixture
def hal_hil_golden(request: pytest.FixtureRequest) -> Callable[..., None]:
    """``hal_hil_golden(log_or_system, name, time_tolerance=None)``: compare with
    ``golden/<name>.log`` beside the test file."""
    bless = request.config.getoption("--hal-hil-bless")
    here = Path(str(request.node.fspath)).parent

    def check(log: str | Path | Embedded, name: str, time_tolerance: float | None = None
              ) -> None:
        if isinstance(log, Embedded):  # its log, flushed
            log.flush()
            log = log.log_path
        assert_golden(log, here / "golden" / f"{name}.log", bless, time_tolerance)

    return check
