"""The scene entries of a rack config: ``obstacles:`` (static boxes the plant adds to the model),
``objects:`` (where the model's free bodies start) and ``sensors:`` (CANopen nodes on the rack
that are not joints). Apart from sim_bridge/config.py so that module stays the bus and the
drives; every error is a :class:`~sim_bridge.config.ConfigError` naming the key, as there.
See docs/scene.md and configs/stanford_arm_hand.yaml.
"""

from __future__ import annotations

import math
from pathlib import Path

from sim_bridge.config import (
    NUM,
    SENSOR_KINDS,
    ConfigError,
    Obstacle,
    SceneObject,
    SensorConfig,
    _get,
    _JointRanges,
    unique_node_id,
)


def _vector(d: dict, key: str, where: str, path: Path, n: int, positive: bool = False
            ) -> tuple[float, ...] | None:
    """``d[key]`` as n finite numbers (None when absent)."""
    if key not in d:
        return None
    v = d[key]
    if not isinstance(v, list) or len(v) != n or not all(
            isinstance(x, NUM) and not isinstance(x, bool) and math.isfinite(x) for x in v):
        raise ConfigError(path, f"{where}{key}", f"must be a list of {n} numbers, got {v!r}")
    if positive and not all(x > 0 for x in v):
        raise ConfigError(path, f"{where}{key}", f"must all be positive, got {v!r}")
    return tuple(float(x) for x in v)


OBSTACLE_KEYS = ("name", "pos", "size", "euler", "quat")


def _entries(raw: dict, key: str, path: Path, keys: tuple[str, ...]) -> list[dict]:
    """A top-level list of mappings (absent or empty: none), each with only ``keys``."""
    if raw.get(key) is None:
        return []
    entries = _get(raw, key, "", path, list)
    for i, o in enumerate(entries):
        if not isinstance(o, dict):
            raise ConfigError(path, f"{key}[{i}]", f"must be a mapping, got {o!r}")
        unknown = sorted(str(k) for k in o if k not in keys)
        if unknown:
            raise ConfigError(path, f"{key}[{i}].{unknown[0]}",
                              f"unknown key (expected {', '.join(keys)})")
    return entries


def obstacles(raw: dict, path: Path, model: _JointRanges) -> tuple[Obstacle, ...]:
    """``obstacles:``: a list of static boxes, each ``{name, pos, size, euler | quat}``."""
    out: list[Obstacle] = []
    for i, o in enumerate(_entries(raw, "obstacles", path, OBSTACLE_KEYS)):
        w = f"obstacles[{i}]."
        name = _get(o, "name", w, path, str, check=lambda v: v.strip() != "",
                    reason="must not be empty")
        if any(ob.name == name for ob in out):
            raise ConfigError(path, f"{w}name", f"obstacle {name!r} is named twice")
        if model.has_geom(name):
            raise ConfigError(path, f"{w}name",
                              f"{name!r} is already a geom of {model.model_path.name}")
        pos = _vector(o, "pos", w, path, 3)
        size = _vector(o, "size", w, path, 3, positive=True)
        if pos is None or size is None:
            raise ConfigError(path, f"{w}{'pos' if pos is None else 'size'}", "missing")
        out.append(Obstacle(name, pos, size, _orientation(o, w, path)))
    return tuple(out)


def _orientation(o: dict, w: str, path: Path) -> tuple[float, ...]:
    """An entry's ``euler`` or ``quat`` as a unit quaternion (w, x, y, z); neither: none."""
    euler, quat = _vector(o, "euler", w, path, 3), _vector(o, "quat", w, path, 4)
    if euler is not None and quat is not None:
        raise ConfigError(path, f"{w}quat", "give euler or quat, not both")
    if quat is not None:
        norm = math.sqrt(sum(x * x for x in quat))
        if norm < 1e-9:
            raise ConfigError(path, f"{w}quat", f"must not be zero, got {list(quat)!r}")
        return tuple(x / norm for x in quat)
    if euler is not None:
        import mujoco
        import numpy as np

        q = np.zeros(4)
        mujoco.mju_euler2Quat(q, np.array(euler), "xyz")  # MuJoCo's default eulerseq
        return tuple(float(x) for x in q)
    return (1.0, 0.0, 0.0, 0.0)


OBJECT_KEYS = ("name", "pos", "euler", "quat")


def objects(raw: dict, path: Path, model: _JointRanges) -> tuple[SceneObject, ...]:
    """``objects:``: initial poses of the model's free bodies, each ``{name, pos, euler |
    quat}``."""
    out: list[SceneObject] = []
    for i, o in enumerate(_entries(raw, "objects", path, OBJECT_KEYS)):
        w = f"objects[{i}]."
        name = _get(o, "name", w, path, str)
        if any(ob.name == name for ob in out):
            raise ConfigError(path, f"{w}name", f"object {name!r} is named twice")
        if not model.has("body", name):
            raise ConfigError(path, f"{w}name", f"no body {name!r} in {model.model_path.name}")
        if not model.is_free_body(name):
            raise ConfigError(path, f"{w}name", f"body {name!r} has no free joint")
        pos = _vector(o, "pos", w, path, 3)
        if pos is None:
            raise ConfigError(path, f"{w}pos", "missing")
        out.append(SceneObject(name, pos, _orientation(o, w, path)))
    return tuple(out)


SENSOR_KEYS = ("kind", "node_id", "site", "name")


def sensors(raw: dict, path: Path, model: _JointRanges, used: set[int]
             ) -> tuple[SensorConfig, ...]:
    """``sensors:``: non-joint nodes, each ``{kind, node_id, site, name}``."""
    out: list[SensorConfig] = []
    for i, o in enumerate(_entries(raw, "sensors", path, SENSOR_KEYS)):
        w = f"sensors[{i}]."
        kind = _get(o, "kind", w, path, str, check=lambda v: v in SENSOR_KINDS,
                    reason=f"must be one of {', '.join(SENSOR_KINDS)}")
        node_id = unique_node_id(o, w, path, used)
        site = _get(o, "site", w, path, str)
        if not model.has("site", site):
            raise ConfigError(path, f"{w}site", f"no site {site!r} in {model.model_path.name}")
        name = _get(o, "name", w, path, str, f"{kind}{node_id}")
        out.append(SensorConfig(kind, node_id, site, name))
    return tuple(out)
