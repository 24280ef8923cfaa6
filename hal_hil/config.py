"""The host's robot configuration (YAML): the bus, the master, and the drives.

Every error names the file, the key and the reason (``ConfigError``). ``configs/robot.yaml``
has the keys; units are the joints' SI units (rad or m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

MODES = ("csp", "segments")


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
    ids: set[int] = set()
    for i, j in enumerate(joints_raw):
        r = _Reader(path, j, f"joints[{i}]")
        node_id = r.number("node_id", 1, 127, integer=True)
        if node_id in ids:
            raise ConfigError(path, r.key("node_id"), f"node id {node_id} is used twice")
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
        joints.append(JointConfig(r.get("name", str), node_id, eds, float(cpu),
                                  (float(lim[0]), float(lim[1])), float(margin), mode))
    return RobotConfig(
        path=path, interface=bus.get("interface", str, "socketcan"),
        channel=str(bus.get("channel", (str, int), "vcan0")),
        bitrate=bus.number("bitrate", 10_000, 1_000_000, 1_000_000, integer=True),
        sync_period_us=sync,
        sync_spin_us=bus.number("sync_spin_us", 0, 1_000_000, 300, integer=True),
        master_node_id=master.number("node_id", 1, 127, 127, integer=True),
        master_heartbeat_ms=master.number("heartbeat_ms", 0, 65535, 100, integer=True),
        node_heartbeat_ms=master.number("node_heartbeat_ms", 0, 65535, 100, integer=True),
        node_timeout_ms=master.number("node_timeout_ms", 0, 65535, 350, integer=True),
        drive_timeout_ms=master.number("drive_timeout_ms", 0, 65535, 500, integer=True),
        model=model, joints=tuple(joints))
