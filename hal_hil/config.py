"""The host's robot configuration (YAML): the bus, the master, and the drives.

Every error names the file, the key and the reason (``ConfigError``). ``configs/robot.yaml``
has the keys; units are the joints' SI units (rad or m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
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
        node_id = r.number("node_id", 1, 127, integer=True)
        if node_id in ids:
            raise ConfigError(path, r.key("node_id"), f"node id {node_id} is used twice")
        if node_id == master_id:  # one heartbeat COB-ID (0x700 + id) for two nodes
            raise ConfigError(path, r.key("node_id"), f"node id {node_id} is the master's "
                              "own (master.node_id)")
        ids.add(node_id)
        eds = path.parent / r.get("eds", str)
        if not eds.is_file():
            raise ConfigError(path, r.key("eds"), f"no such file {eds}")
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
        model=model, joints=tuple(joints))
