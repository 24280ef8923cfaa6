"""The rack's configuration (YAML): the model, the bus, and one drive per joint.

Every error names the file, the key and the reason (``ConfigError``), so ``hal-sim`` can say in
one line what is wrong. See ``configs/stanford_arm.yaml`` for the keys (and
``configs/stanford_arm_obstacle.yaml`` for ``obstacles:``, static boxes the plant adds to the
model so that a guarded move has something to run into; ``configs/stanford_arm_hand.yaml`` and
docs/scene.md for ``objects:``, where the scene's free bodies start, and ``sensors:``, CANopen
nodes on the rack that are not joints, e.g. a wrist force/torque sensor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from firmware_model.drive_profile import PROFILES


class ConfigError(ValueError):
    """A configuration problem: ``file: key: reason``."""

    def __init__(self, path: Path | str, key: str, reason: str) -> None:
        super().__init__(f"{path}: {key}: {reason}")
        self.path, self.key, self.reason = str(path), key, reason


@dataclass(frozen=True)
class BrakeConfig:
    holding: float  # N m (or N) the closed brake holds
    release_ms: int
    engage_ms: int


@dataclass(frozen=True)
class GainsConfig:
    kp: float
    kd: float
    ki: float = 0.0
    integral_limit: float = 0.0


@dataclass(frozen=True)
class JointConfig:
    name: str
    node_id: int
    encoder_counts: int
    gear: float | None  # revolute: motor revolutions per joint revolution
    lead: float | None  # prismatic: m per motor revolution
    warning_margin: float
    max_torque: float
    brake: BrakeConfig
    gains: GainsConfig
    profile: str = "full"  # drive profile name (firmware_model.drive_profile.PROFILES)
    initial_position: float = 0.0  # rad or m: where the plant's joint starts

    def counts_per_unit(self, prismatic: bool) -> float:
        """Encoder counts per rad (revolute) or per m (prismatic)."""
        if prismatic:
            assert self.lead is not None
            return self.encoder_counts / self.lead
        assert self.gear is not None
        return self.encoder_counts * self.gear / (2.0 * math.pi)


@dataclass(frozen=True)
class Obstacle:
    """A static box in the world that the arm's links collide with (the plant adds it to the
    model as a geom of class ``obstacle``). Position and half-extents in m, in the world
    frame; the orientation as a unit quaternion (w, x, y, z), converted from ``euler`` here so
    that the plant never depends on the model's ``<compiler angle>``."""

    name: str
    pos: tuple[float, ...]  # x, y, z
    size: tuple[float, ...]  # half-extents hx, hy, hz
    quat: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SceneObject:
    """Where a free body of the model (a block) starts: position in m and orientation as a
    unit quaternion (w, x, y, z), world frame. The body's shape and mass are the MJCF's; only
    its pose is configuration, so that a program and the scene agree on where it is."""

    name: str
    pos: tuple[float, ...]
    quat: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0)


SENSOR_KINDS = ("force_torque",)


@dataclass(frozen=True)
class SensorConfig:
    """A CANopen node on the rack that is not a joint's drive: ``force_torque`` is a wrist
    force/torque sensor (``firmware_model.ft_sensor.ForceTorqueNode``) measuring the wrench
    of the model's force/torque sensor pair on ``site``."""

    kind: str
    node_id: int
    site: str
    name: str = ""


@dataclass(frozen=True)
class RackConfig:
    path: Path
    model: Path
    servo_period_us: int
    bitrate: int
    sync_period_us: int
    sync_timeout_periods: float
    master_node_id: int | None
    master_heartbeat_timeout_ms: int = 0
    joints: tuple[JointConfig, ...] = field(default_factory=tuple)
    obstacles: tuple[Obstacle, ...] = ()
    objects: tuple[SceneObject, ...] = ()
    sensors: tuple[SensorConfig, ...] = ()


def _get(d: dict, key: str, where: str, path: Path, kind: type | tuple, default: Any = ...,
         check: Any = None, reason: str = "") -> Any:
    if key not in d:
        if default is ...:
            raise ConfigError(path, f"{where}{key}", "missing")
        return default
    v = d[key]
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if isinstance(v, bool) or not isinstance(v, kinds):
        names = " or ".join(k.__name__ for k in kinds)
        raise ConfigError(path, f"{where}{key}", f"must be {names}, got {v!r}")
    if isinstance(v, float) and not math.isfinite(v):
        raise ConfigError(path, f"{where}{key}", f"must be finite, got {v!r}")
    if check is not None and not check(v):
        raise ConfigError(path, f"{where}{key}", f"{reason}, got {v!r}")
    return v


NUM = (int, float)


def unique_node_id(d: dict, where: str, path: Path, used: set[int]) -> int:
    """``node_id`` of a joint or sensor entry: 1..127 and not one another entry has."""
    node_id = _get(d, "node_id", where, path, int, check=lambda v: 1 <= v <= 127,
                   reason="must be 1..127")
    if node_id in used:
        raise ConfigError(path, f"{where}node_id", f"node id {node_id} is used twice")
    used.add(node_id)
    return node_id


class _JointRanges:
    """The model, loaded on first use (only ``initial_position`` and ``obstacles`` need it:
    a config without them loads without MuJoCo)."""

    def __init__(self, path: Path, model: Path) -> None:
        self.path, self.model_path = path, model
        self._model: Any = None

    def model(self) -> Any:
        import mujoco

        if self._model is None:
            try:
                self._model = mujoco.MjModel.from_xml_path(str(self.model_path))
            except ValueError as exc:
                raise ConfigError(self.path, "model", f"cannot load {self.model_path}: "
                                  f"{str(exc).splitlines()[0]}") from None
        return self._model

    def has_geom(self, name: str) -> bool:
        import mujoco

        return mujoco.mj_name2id(self.model(), mujoco.mjtObj.mjOBJ_GEOM, name) >= 0

    def has(self, kind: str, name: str) -> bool:
        """Whether the model has a ``kind`` ("body", "site", ...) of that name."""
        import mujoco

        obj = getattr(mujoco.mjtObj, f"mjOBJ_{kind.upper()}")
        return mujoco.mj_name2id(self.model(), obj, name) >= 0

    def is_free_body(self, name: str) -> bool:
        """Whether body ``name``'s first joint is a free joint."""
        import mujoco

        m = self.model()
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        j = int(m.body_jntadr[b])
        return j >= 0 and int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)

    def of(self, joint: str, key: str) -> tuple[float, float]:
        import mujoco

        m = self.model()
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)
        if jid < 0:
            raise ConfigError(self.path, key, f"no joint {joint!r} in {self.model_path}")
        if not m.jnt_limited[jid]:
            return -math.inf, math.inf
        lo, hi = m.jnt_range[jid]
        return float(lo), float(hi)


# libyaml's parser where PyYAML has it (a rack's config in under a millisecond instead of
# some 7 ms: every embedded boot, every test, reads one), with the same safe constructor
_FAST_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _parse_yaml(text: str) -> object:
    """``yaml.safe_load(text)``; a document it refuses is parsed again by the pure-Python
    loader, so that the error (and its message) is the one ``safe_load`` gives."""
    try:
        return yaml.load(text, Loader=_FAST_LOADER)  # (a safe loader: SafeConstructor)
    except yaml.YAMLError:
        return yaml.safe_load(text)


def load_rack_config(path: str | Path) -> RackConfig:
    # (here, not at the top: sim_bridge.scene_config builds on this module's helpers)
    from sim_bridge.scene_config import objects, obstacles, sensors

    path = Path(path)
    try:
        raw = _parse_yaml(path.read_text())
    except OSError as exc:
        raise ConfigError(path, "(file)", exc.strerror or str(exc)) from None
    except yaml.YAMLError as exc:
        raise ConfigError(path, "(file)", f"not valid YAML: {exc}".splitlines()[0]) from None
    if not isinstance(raw, dict):
        raise ConfigError(path, "(file)", "must be a mapping at the top level")
    model = path.parent / _get(raw, "model", "", path, str)
    if not model.is_file():
        raise ConfigError(path, "model", f"no such file {model}")
    servo = _get(raw, "servo_period_us", "", path, int, 1000, lambda v: 100 <= v <= 100_000,
                 "must be 100..100000")
    bus = _get(raw, "bus", "", path, dict, {})
    bitrate = _get(bus, "bitrate", "bus.", path, int, 1_000_000,
                   lambda v: v in (10_000, 20_000, 50_000, 125_000, 250_000, 500_000, 800_000,
                                   1_000_000), "must be a CiA 301 bit rate")
    sync = _get(bus, "sync_period_us", "bus.", path, int, 10_000,
                lambda v: v >= servo and v % servo == 0,
                f"must be a positive multiple of servo_period_us ({servo})")
    timeout = _get(bus, "sync_timeout_periods", "bus.", path, NUM, 3, lambda v: v >= 1.5,
                   "must be at least 1.5")
    master = _get(raw, "master_node_id", "", path, int, None, lambda v: 1 <= v <= 127,
                  "must be 1..127")
    hb_timeout = _get(raw, "master_heartbeat_timeout_ms", "", path, int, 0,
                      lambda v: 0 <= v <= 65535, "must be 0..65535")
    if hb_timeout and master is None:
        raise ConfigError(path, "master_heartbeat_timeout_ms", "needs master_node_id")
    joints_raw = _get(raw, "joints", "", path, list, check=lambda v: len(v) > 0,
                      reason="must list at least one joint")
    joints = []
    seen: set[int] = set()
    ranges = _JointRanges(path, model)
    for i, j in enumerate(joints_raw):
        w = f"joints[{i}]."
        if not isinstance(j, dict):
            raise ConfigError(path, f"joints[{i}]", "must be a mapping")
        node_id = unique_node_id(j, w, path, seen)
        b = _get(j, "brake", w, path, dict)
        g = _get(j, "gains", w, path, dict)
        positive = (lambda v: v > 0, "must be positive")
        nonneg = (lambda v: v >= 0, "must not be negative")
        name = _get(j, "name", w, path, str)
        profile = _get(j, "profile", w, path, str, "full", lambda v: v in PROFILES,
                       f"must be one of {', '.join(sorted(PROFILES))}")
        initial = 0.0
        if "initial_position" in j:
            lo, hi = ranges.of(name, f"{w}name")
            initial = float(_get(j, "initial_position", w, path, NUM,
                                 check=lambda v, lo=lo, hi=hi: lo <= v <= hi,
                                 reason=f"must lie in the joint's range [{lo}, {hi}] "
                                        f"of the model"))
        joints.append(JointConfig(
            name=name,
            node_id=node_id,
            encoder_counts=_get(j, "encoder_counts", w, path, int, check=positive[0],
                                reason=positive[1]),
            gear=_get(j, "gear", w, path, NUM, None, *positive),
            lead=_get(j, "lead", w, path, NUM, None, *positive),
            warning_margin=_get(j, "warning_margin", w, path, NUM, check=positive[0],
                                reason=positive[1]),
            max_torque=_get(j, "max_torque", w, path, NUM, check=positive[0],
                            reason=positive[1]),
            brake=BrakeConfig(
                holding=_get(b, "holding", f"{w}brake.", path, NUM, check=nonneg[0],
                             reason=nonneg[1]),
                release_ms=_get(b, "release_ms", f"{w}brake.", path, int, 40,
                                lambda v: 0 <= v <= 65535, "must be 0..65535"),
                engage_ms=_get(b, "engage_ms", f"{w}brake.", path, int, 30,
                               lambda v: 0 <= v <= 65535, "must be 0..65535")),
            gains=GainsConfig(
                kp=_get(g, "kp", f"{w}gains.", path, NUM, check=nonneg[0], reason=nonneg[1]),
                kd=_get(g, "kd", f"{w}gains.", path, NUM, check=nonneg[0], reason=nonneg[1]),
                ki=_get(g, "ki", f"{w}gains.", path, NUM, 0.0, *nonneg),
                integral_limit=_get(g, "integral_limit", f"{w}gains.", path, NUM, 0.0,
                                    *nonneg)),
            profile=profile,
            initial_position=initial,
        ))
    return RackConfig(path=path, model=model, servo_period_us=servo, bitrate=bitrate,
                      sync_period_us=sync, sync_timeout_periods=float(timeout),
                      master_node_id=master, master_heartbeat_timeout_ms=hb_timeout,
                      joints=tuple(joints), obstacles=obstacles(raw, path, ranges),
                      objects=objects(raw, path, ranges),
                      sensors=sensors(raw, path, ranges, seen))
