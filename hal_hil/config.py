"""The host's robot configuration (YAML): the bus, the master, and the drives.

Every error names the file, the key and the reason (``ConfigError``). ``configs/robot.yaml``
has the keys; units are the joints' SI units (rad or m). The optional ``hand:`` (a CiA 402
drive in profile position, not one of the joints) and ``force_sensor:`` (the wrist sensor
node) sections are documented key by key in docs/connecting-a-drive.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from hal_hil.drives import FEED_FORWARD_KINDS, PDO_SLOTS, DriveProfile, ObjectRef, StartupWrite

MODES = ("csp", "segments")
TRACK_CHOICES = ("auto", "drive", "host")


class ConfigError(ValueError):
    def __init__(self, path: Path | str, key: str, reason: str) -> None:
        super().__init__(f"{path}: {key}: {reason}")
        self.path, self.key, self.reason = str(path), key, reason


@dataclass(frozen=True)
class JointConfig:
    name: str
    node_id: int
    eds: Path
    counts_per_unit: float
    limits: tuple[float, float]  # L1, L2
    warning_margin: float
    mode: str  # "csp" or "segments"
    prismatic: bool = False
    drive: DriveProfile = field(default_factory=DriveProfile)

    @property
    def tracks(self) -> tuple[float, float]:
        return self.limits[0] + self.warning_margin, self.limits[1] - self.warning_margin


HAND_MOTORS = ("linear", "rotary")
# objects the hand's PDOs carry besides the joints' (hal_hil/hand.py): velocity and torque
# actual every SYNC (stall and grip force), max torque 0x6072 by event (the grip force)
HAND_PDO = {"tpdo2": (ObjectRef(0x606C), ObjectRef(0x6077)), "rpdo4": (ObjectRef(0x6072),)}


@dataclass(frozen=True)
class HandConfig:
    """The optional ``hand:``: a CiA 402 drive in profile position opening and closing the
    fingers. ``joint`` is its drive as the master handles every drive (boot, heartbeat, EMCY,
    ``stop_drives``), mode ``pp``; it is not one of the robot's joints."""

    joint: JointConfig
    lead: float | None  # m of opening per motor revolution (None: counts_per_unit given)
    max_force: float  # N: the strongest grip the host asks for
    speed: float  # m/s of opening (0x6081)
    acceleration: float  # m/s^2 (0x6083, 0x6084)
    motor: str  # "linear": 0x6076/0x6077 are the fingers' force; "rotary": motor torque
    timeout_ms: int  # an action not done by then has failed
    stall_ms: int  # fingers still for this long with the grip force reached: holding

    @property
    def name(self) -> str:
        return self.joint.name

    @property
    def node_id(self) -> int:
        return self.joint.node_id

    @property
    def limits(self) -> tuple[float, float]:
        """(closed, open), m."""
        return self.joint.limits

    @property
    def targets(self) -> tuple[float, float]:
        """Where close/center and open go: the limits, inside the warning tracks."""
        return self.joint.tracks


@dataclass(frozen=True)
class ForceSensorConfig:
    """The optional ``force_sensor:``: the wrist force/torque sensor node (docs/ft-sensor.md)."""

    name: str
    node_id: int
    eds: Path
    force_resolution: float | None  # N per count; None: 0x2A10:01 (read at boot, or EDS)
    torque_resolution: float | None  # N m per count; None: 0x2A10:02
    stale_syncs: int  # no complete sample for more SYNCs than this: stale


@dataclass(frozen=True)
class RobotConfig:
    path: Path
    interface: str
    channel: str
    bitrate: int
    sync_period_us: int
    sync_spin_us: int  # real time without BCM: spin this long before each SYNC
    master_node_id: int
    master_heartbeat_ms: int
    node_heartbeat_ms: int
    node_timeout_ms: int
    drive_timeout_ms: int
    model: Path | None
    joints: tuple[JointConfig, ...]
    hand: HandConfig | None = None  # the optional ``hand:`` (hal_hil/hand.py)
    force_sensor: ForceSensorConfig | None = None  # the optional ``force_sensor:``

    @property
    def drives(self) -> tuple[JointConfig, ...]:
        """Every CiA 402 drive the master boots, watches and stops: the joints, then the
        hand's (which is not a joint: the language's arm group is the joints alone)."""
        return self.joints if self.hand is None else (*self.joints, self.hand.joint)


class _Reader:
    """Typed access to one mapping of the file, with errors that say where."""

    def __init__(self, path: Path, data: Any, where: str) -> None:
        if not isinstance(data, dict):
            raise ConfigError(path, where or "(file)", "must be a mapping")
        self.path, self.data, self.where = path, data, where

    def key(self, k: str) -> str:
        return f"{self.where}.{k}" if self.where else k

    def get(self, k: str, kind: type | tuple[type, ...], default: Any = ...) -> Any:
        if k not in self.data:
            if default is ...:
                raise ConfigError(self.path, self.key(k), "missing")
            return default
        v = self.data[k]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if isinstance(v, bool) or not isinstance(v, kinds):
            names = " or ".join(t.__name__ for t in kinds)
            raise ConfigError(self.path, self.key(k), f"must be {names}, got {v!r}")
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(self.path, self.key(k), f"must be finite, got {v!r}")
        return v

    def number(self, k: str, lo: float, hi: float, default: Any = ...,
               integer: bool = False) -> Any:
        v = self.get(k, int if integer else (int, float), default)
        if v is not None and not lo <= v <= hi:
            raise ConfigError(self.path, self.key(k), f"must be {lo:g}..{hi:g}, got {v!r}")
        return v

    def sub(self, k: str, default: Any = ...) -> _Reader:
        return _Reader(self.path, self.get(k, dict, default), self.key(k))


def _object(r: _Reader, key: str, text: Any) -> ObjectRef:
    try:
        if isinstance(text, bool) or not isinstance(text, (str, int)):
            raise ValueError
        ref = ObjectRef.parse(text)
        if not (0 <= ref.index <= 0xFFFF and 0 <= ref.sub <= 0xFF):
            raise ValueError
        return ref
    except ValueError:
        raise ConfigError(r.path, key, f"must be an object like 0x607A or 0x607A:00, "
                          f"got {text!r}") from None


def _drive_profile(r: _Reader, cpu: float, prismatic: bool) -> DriveProfile:
    """The joint's ``drive:`` mapping (docs/connecting-a-drive.md lists every key)."""
    known = {"feed_forward", "pdo", "startup_sdo", "position_window", "position_window_ms",
             "brake_release_ms", "brake_engage_ms", "brake_open_bit", "warning_tracks"}
    for k in r.data:
        if k not in known:
            raise ConfigError(r.path, r.key(str(k)),
                              f"unknown key (one of {', '.join(sorted(known))})")
    ff = r.get("feed_forward", str, "auto")
    if ff not in FEED_FORWARD_KINDS:
        raise ConfigError(r.path, r.key("feed_forward"),
                          f"must be one of {', '.join(FEED_FORWARD_KINDS)}, got {ff!r}")
    tracks = r.get("warning_tracks", str, "auto")
    if tracks not in TRACK_CHOICES:
        raise ConfigError(r.path, r.key("warning_tracks"),
                          f"must be one of {', '.join(TRACK_CHOICES)}, got {tracks!r}")
    pdo: dict[str, tuple[ObjectRef, ...]] = {}
    pr = r.sub("pdo", {})
    for name in pr.data:
        if name not in PDO_SLOTS:
            raise ConfigError(r.path, pr.key(str(name)),
                              f"must be one of {', '.join(PDO_SLOTS)}")
        lst = pr.get(name, list)
        pdo[name] = tuple(_object(r, f"{pr.key(name)}[{i}]", e) for i, e in enumerate(lst))
    writes = []
    for i, w in enumerate(r.get("startup_sdo", list, [])):
        wr = _Reader(r.path, w, f"{r.key('startup_sdo')}[{i}]")
        ref = _object(wr, wr.key("index"), wr.get("index", (str, int)))
        sub = wr.number("sub", 0, 255, ref.sub, integer=True)
        writes.append(StartupWrite(ObjectRef(ref.index, sub), wr.get("value", (int, float))))
    # default window: 0.001 rad or 0.2 mm, and never below 16 encoder counts
    window = r.number("position_window", 0.0, 1e9, None)
    if window is None:
        window = max(16.0 / cpu, 2e-4 if prismatic else 1e-3)
    if not window > 0:
        raise ConfigError(r.path, r.key("position_window"), "must be positive")
    bit = r.number("brake_open_bit", 0, 15, None, integer=True)
    if bit is not None and bit in (0, 1, 2, 3, 5, 6, 10, 12):
        raise ConfigError(r.path, r.key("brake_open_bit"),
                          f"bit {bit} is a CiA 402 state or mode bit; use 8, 14 or 15")
    return DriveProfile(
        feed_forward=ff, pdo=pdo, startup_sdo=tuple(writes), position_window=float(window),
        position_window_ms=r.number("position_window_ms", 0, 65535, 10, integer=True),
        brake_release_ms=r.number("brake_release_ms", 0, 65535, 100, integer=True),
        brake_engage_ms=r.number("brake_engage_ms", 0, 65535, 100, integer=True),
        brake_open_bit=bit, warning_tracks=tracks)


def load_robot_config(path: str | Path) -> RobotConfig:
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(path, "(file)", exc.strerror or str(exc)) from None
    except yaml.YAMLError as exc:
        raise ConfigError(path, "(file)", f"not valid YAML: {exc}".splitlines()[0]) from None
    top = _Reader(path, raw, "")
    bus = top.sub("bus")
    master = top.sub("master", {})
    sync = bus.number("sync_period_us", 500, 1_000_000, 10_000, integer=True)
    model_name = top.get("model", str, None)
    model = path.parent / model_name if model_name else None
    if model is not None and not model.is_file():
        raise ConfigError(path, "model", f"no such file {model}")
    joints_raw = top.get("joints", list)
    if not joints_raw:
        raise ConfigError(path, "joints", "must list at least one joint")
    joints = []
    master_id = master.number("node_id", 1, 127, 127, integer=True)
    ids: set[int] = set()
    for i, j in enumerate(joints_raw):
        r = _Reader(path, j, f"joints[{i}]")
        node_id = _node_id(r, ids, master_id)
        eds = _eds(r)
        cpu = r.get("counts_per_unit", (int, float), None)
        if cpu is None:
            enc = r.number("encoder_counts", 1, 2**31, integer=True)
            gear, lead = r.get("gear", (int, float), None), r.get("lead", (int, float), None)
            if (gear is None) == (lead is None):
                raise ConfigError(path, r.key("gear"),
                                  "give exactly one of gear (revolute) or lead (prismatic)")
            cpu = enc * gear / (2 * math.pi) if gear is not None else enc / lead
        if not cpu > 0:
            raise ConfigError(path, r.key("counts_per_unit"), f"must be positive, got {cpu}")
        lim = r.get("limits", list)
        if len(lim) != 2 or not all(isinstance(x, (int, float)) for x in lim) \
                or not lim[0] < lim[1]:
            raise ConfigError(path, r.key("limits"), f"must be [L1, L2] with L1 < L2, got {lim}")
        margin = r.number("warning_margin", 0.0, (lim[1] - lim[0]) / 2, 0.0)
        mode = r.get("mode", str, "csp")
        if mode not in MODES:
            raise ConfigError(path, r.key("mode"), f"must be one of {', '.join(MODES)}")
        prismatic = r.get("lead", (int, float), None) is not None
        drive = _drive_profile(r.sub("drive", {}), float(cpu), prismatic)
        joints.append(JointConfig(r.get("name", str), node_id, eds, float(cpu),
                                  (float(lim[0]), float(lim[1])), float(margin), mode,
                                  prismatic, drive))
    hand = _hand(top, ids, master_id)
    sensor = _force_sensor(top, ids, master_id)
    return RobotConfig(
        path=path, interface=bus.get("interface", str, "socketcan"),
        channel=str(bus.get("channel", (str, int), "vcan0")),
        bitrate=bus.number("bitrate", 10_000, 1_000_000, 1_000_000, integer=True),
        sync_period_us=sync,
        sync_spin_us=bus.number("sync_spin_us", 0, 1_000_000, 300, integer=True),
        master_node_id=master_id,
        master_heartbeat_ms=master.number("heartbeat_ms", 0, 65535, 100, integer=True),
        node_heartbeat_ms=master.number("node_heartbeat_ms", 0, 65535, 100, integer=True),
        node_timeout_ms=master.number("node_timeout_ms", 0, 65535, 350, integer=True),
        drive_timeout_ms=master.number("drive_timeout_ms", 0, 65535, 500, integer=True),
        model=model, joints=tuple(joints), hand=hand, force_sensor=sensor)



def _node_id(r: _Reader, ids: set[int], master_id: int) -> int:
    """A drive's or the sensor's ``node_id``: 1..127, once, not the master's (one heartbeat
    COB-ID, 0x700 + id, for two nodes)."""
    node_id = r.number("node_id", 1, 127, integer=True)
    if node_id in ids:
        raise ConfigError(r.path, r.key("node_id"), f"node id {node_id} is used twice")
    if node_id == master_id:
        raise ConfigError(r.path, r.key("node_id"), f"node id {node_id} is the master's own "
                          "(master.node_id)")
    ids.add(node_id)
    return node_id


def _eds(r: _Reader) -> Path:
    eds = r.path.parent / r.get("eds", str)
    if not eds.is_file():
        raise ConfigError(r.path, r.key("eds"), f"no such file {eds}")
    return eds


def _only(r: _Reader, known: set[str]) -> None:
    for k in r.data:
        if k not in known:
            raise ConfigError(r.path, r.key(str(k)),
                              f"unknown key (one of {', '.join(sorted(known))})")


def _hand(top: _Reader, ids: set[int], master_id: int) -> HandConfig | None:
    """``hand:`` (docs/connecting-a-drive.md, "robot.yaml: the hand")."""
    if top.data.get("hand") is None:
        return None
    r = top.sub("hand")
    _only(r, {"name", "node_id", "eds", "encoder_counts", "lead", "counts_per_unit", "limits",
              "warning_margin", "max_force", "speed", "acceleration", "motor", "timeout_ms",
              "stall_ms", "drive"})
    node_id = _node_id(r, ids, master_id)
    eds = _eds(r)
    lead = r.get("lead", (int, float), None)
    cpu = r.get("counts_per_unit", (int, float), None)
    if (lead is None) == (cpu is None):
        raise ConfigError(r.path, r.key("lead"), "give lead (with encoder_counts) or "
                          "counts_per_unit")
    if lead is not None:
        if not lead > 0:
            raise ConfigError(r.path, r.key("lead"), f"must be positive, got {lead}")
        cpu = r.number("encoder_counts", 1, 2**31, integer=True) / lead
    if not cpu > 0:
        raise ConfigError(r.path, r.key("counts_per_unit"), f"must be positive, got {cpu}")
    lim = r.get("limits", list)
    if len(lim) != 2 or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                for x in lim) or not 0 <= lim[0] < lim[1]:
        raise ConfigError(r.path, r.key("limits"),
                          f"must be [closed, open] in m with 0 <= closed < open, got {lim}")
    closed, opened = float(lim[0]), float(lim[1])
    # the targets stay off the warning tracks: a profile-position target inside one is
    # deflected by the drive (the swing-time formula) and never reported reached
    margin = float(r.number("warning_margin", 0.0, (opened - closed) / 2 * 0.999, 0.0))
    motor = r.get("motor", str, "linear")
    if motor not in HAND_MOTORS:
        raise ConfigError(r.path, r.key("motor"), f"must be one of {', '.join(HAND_MOTORS)}")
    if motor == "rotary" and lead is None:
        raise ConfigError(r.path, r.key("motor"), "rotary needs lead (force from torque)")
    max_force = r.number("max_force", 1e-6, 1e6)
    speed = r.number("speed", 1e-6, 10.0, 0.05)
    acceleration = r.number("acceleration", 1e-6, 1000.0, 0.5)
    dr = r.sub("drive", {})
    for k in ("feed_forward", "warning_tracks"):
        if k in dr.data:
            raise ConfigError(r.path, dr.key(k), "not used by the hand (profile position)")
    profile = _drive_profile(dr, float(cpu), True)

    def counts(x: float) -> int:
        return round(x * cpu)

    # profile position's own parameters, the range as software limits (max first, so that
    # min < max at every write), and a following-error window over the whole range: fingers
    # stopped by what they hold have a following error by design
    setup = [(0x6081, 0, counts(speed)), (0x6083, 0, counts(acceleration)),
             (0x6084, 0, counts(acceleration)), (0x607D, 2, 0x7FFFFFFF),
             (0x607D, 1, counts(closed)), (0x607D, 2, counts(opened)),
             (0x6065, 0, counts(1.1 * (opened - closed)))]
    drive = replace(profile, feed_forward="off", warning_tracks="auto" if margin else "host",
                    pdo={**HAND_PDO, **profile.pdo},
                    startup_sdo=(*(StartupWrite(ObjectRef(i, sub), v) for i, sub, v in setup),
                                 *profile.startup_sdo))
    joint = JointConfig(r.get("name", str, "hand"), node_id, eds, float(cpu), (closed, opened),
                        margin, "pp", True, drive)
    return HandConfig(joint, None if lead is None else float(lead), float(max_force),
                      float(speed), float(acceleration), motor,
                      r.number("timeout_ms", 1, 600_000, 5000, integer=True),
                      r.number("stall_ms", 1, 10_000, 50, integer=True))


def _force_sensor(top: _Reader, ids: set[int], master_id: int) -> ForceSensorConfig | None:
    """``force_sensor:`` (docs/connecting-a-drive.md, "robot.yaml: the force sensor")."""
    if top.data.get("force_sensor") is None:
        return None
    r = top.sub("force_sensor")
    _only(r, {"name", "node_id", "eds", "force_resolution", "torque_resolution",
              "stale_syncs"})
    node_id = _node_id(r, ids, master_id)
    eds = _eds(r)
    return ForceSensorConfig(
        r.get("name", str, "force_sensor"), node_id, eds,
        r.number("force_resolution", 1e-12, 1e6, None),
        r.number("torque_resolution", 1e-12, 1e6, None),
        r.number("stale_syncs", 1, 1000, 3, integer=True))
