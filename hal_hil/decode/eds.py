"""Which EDS describes which node: from a robot config, a rack config, ``--eds NODE=FILE``, else
this project's own drive (``configs/servo_drive.eds``).

The rack config is read as YAML here rather than through sim_bridge (hal_hil never imports the
simulation): a joint's ``profile`` names its EDS as ``firmware_model/drive_profile.py`` does
(``full`` -> ``configs/servo_drive.eds``, ``plain`` -> ``configs/plain_drive.eds``; a test
checks the two tables agree).
"""

from __future__ import annotations

import functools
from pathlib import Path

import canopen
import yaml

from hal_hil.config import ConfigError, load_robot_config
from hal_hil.project import CONFIGS

DEFAULT_EDS = CONFIGS / "servo_drive.eds"
PROFILE_EDS = {"full": CONFIGS / "servo_drive.eds", "plain": CONFIGS / "plain_drive.eds"}


class EdsError(ValueError):
    """A config, EDS or ``--eds`` option the decoder cannot use; the message is one line."""


@functools.lru_cache(maxsize=32)
def _parse(path: str) -> canopen.ObjectDictionary:
    return canopen.import_od(path, 0)


def load_dictionary(path: str | Path) -> canopen.ObjectDictionary:
    """canopen's dictionary of an EDS (parsed once per file, node id 0: ``$NODEID`` defaults
    hold the offset). Raises EdsError."""
    p = Path(path)
    if not p.is_file():
        raise EdsError(f"{p}: no such EDS file")
    try:
        return _parse(str(p.resolve()))
    except Exception as exc:  # configparser's errors, ValueError, KeyError ...
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise EdsError(f"{p}: not a usable EDS: {reason}") from None


SENSOR_EDS = {"force_torque": CONFIGS / "ft_sensor.eds"}  # a rack's sensors: kind -> EDS


def eds_from_robot_config(path: str | Path) -> dict[int, Path]:
    """node id -> EDS of each drive of a hal_hil robot config (``joints[].eds``, the
    ``hand:``'s) and of its ``force_sensor:``."""
    try:
        cfg = load_robot_config(path)
    except ConfigError as exc:
        raise EdsError(str(exc)) from None
    out = {j.node_id: j.eds for j in cfg.drives}
    if cfg.force_sensor is not None:
        out[cfg.force_sensor.node_id] = cfg.force_sensor.eds
    return out


def eds_from_rack_config(path: str | Path) -> dict[int, Path]:
    """node id -> EDS of each joint of a rack config (``joints[].node_id``, ``profile``)."""
    p = Path(path)
    try:
        raw = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise EdsError(f"{p}: (file): {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise EdsError(f"{p}: (file): not valid YAML: {str(exc).splitlines()[0]}") from None
    joints = raw.get("joints") if isinstance(raw, dict) else None
    if not isinstance(joints, list) or not joints:
        raise EdsError(f"{p}: joints: must list at least one joint")
    out: dict[int, Path] = {}
    for i, j in enumerate(joints):
        node = j.get("node_id") if isinstance(j, dict) else None
        if isinstance(node, bool) or not isinstance(node, int) or not 1 <= node <= 127:
            raise EdsError(f"{p}: joints[{i}].node_id: must be an integer 1..127, got {node!r}")
        profile = j.get("profile", "full")
        if profile not in PROFILE_EDS:
            raise EdsError(f"{p}: joints[{i}].profile: must be one of "
                           f"{', '.join(PROFILE_EDS)}, got {profile!r}")
        out[node] = PROFILE_EDS[profile]
    for sensor in raw.get("sensors") or []:  # (the rack checks them itself)
        node = sensor.get("node_id") if isinstance(sensor, dict) else None
        if isinstance(node, int) and sensor.get("kind") == "force_torque":
            out[node] = SENSOR_EDS["force_torque"]
    return out


def parse_eds_option(text: str) -> tuple[int | None, Path]:
    """``NODE=FILE`` (node 1..127) or ``FILE`` (every node without one of its own)."""
    node_text, sep, file = text.partition("=")
    if not sep:
        return None, Path(text)
    try:
        node = int(node_text, 0)
    except ValueError:
        node = -1
    if not 1 <= node <= 127 or not file:
        raise EdsError(f"--eds {text}: must be NODE=FILE with NODE 1..127, or FILE")
    return node, Path(file)


def eds_map(robot: str | Path | None = None, rack: str | Path | None = None,
            options: list[str] | tuple[str, ...] = (),
            default: str | Path | None = None) -> tuple[dict[int, Path], Path]:
    """Per-node EDS and the default for other nodes, in rising precedence: robot config,
    rack config, ``--eds`` options. Every file is checked (parsed) here. Raises EdsError."""
    nodes: dict[int, Path] = {}
    if robot is not None:
        nodes.update(eds_from_robot_config(robot))
    if rack is not None:
        nodes.update(eds_from_rack_config(rack))
    fallback = Path(default) if default is not None else DEFAULT_EDS
    for text in options:
        node, file = parse_eds_option(text)
        if node is None:
            fallback = file
        else:
            nodes[node] = file
    for file in {*nodes.values(), fallback}:
        load_dictionary(file)
    return nodes, fallback

