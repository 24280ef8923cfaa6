"""SDO access to one drive and its configuration at boot, for the master (``master.py``).

Every SDO the host makes goes through these functions, so every failure is one
:class:`MasterError` that names the node, the object, the value and the abort code with its
CiA 301 meaning. :func:`configure` is the master's configuration of a drive after its boot-up:
the identity check against its EDS, the PDO layout by the CiA 301 remapping procedure, the
heartbeats, the SYNC period (0x1006) and the interpolation period (0x60C2) from the one SYNC
period of the config, the warning tracks where the drive has them, then the drive profile's
start-up writes.
"""

from __future__ import annotations

import struct
from typing import Any

import canopen

from hal_hil.config import RobotConfig
from hal_hil.drives import Pdo, interpolation_period
from hal_hil.joint_link import JointLink

PDO_INVALID = 0x80000000


class MasterError(RuntimeError):
    """A drive that does not boot, answers the wrong identity, or refuses its configuration."""


def who(link: JointLink) -> str:
    return f"node {link.cfg.node_id} ({link.cfg.name})"


def od_var(od: canopen.ObjectDictionary, index: int,
           sub: int) -> canopen.objectdictionary.ODVariable:
    """The variable ``index:sub`` of an object dictionary (a VAR object's own for any sub)."""
    obj = od[index]
    if isinstance(obj, canopen.objectdictionary.ODVariable):
        return obj
    return obj[sub]


def _abort_text(exc: canopen.SdoAbortedError) -> str:
    text = str(exc)
    return text.split(", ", 1)[1] if text.startswith("Code ") and ", " in text else text


def write(link: JointLink, index: int, sub: int, value: Any) -> None:
    """One SDO download; a refusal is a :class:`MasterError` naming node, object, code."""
    write_to(link.node, who(link), index, sub, value)


def write_to(node: canopen.RemoteNode, name: str, index: int, sub: int, value: Any) -> None:
    """:func:`write` to any node (``name`` says which in the errors: a drive, the sensor)."""
    try:
        data = od_var(node.object_dictionary, index, sub).encode_raw(value)
        node.sdo.download(index, sub, data)
    except canopen.SdoAbortedError as exc:
        raise MasterError(f"{name} refused 0x{index:04X}:{sub:02X} = "
                          f"{value!r}: abort 0x{exc.code:08X} ({_abort_text(exc)})") from None
    except canopen.SdoCommunicationError as exc:
        raise MasterError(f"{name} did not answer 0x{index:04X}:{sub:02X}: "
                          f"{exc}") from None
    except (KeyError, TypeError, ValueError, struct.error) as exc:
        raise MasterError(f"{name}: cannot write 0x{index:04X}:{sub:02X} = "
                          f"{value!r}: {exc}") from None


def read(link: JointLink, index: int, sub: int = 0) -> Any:
    """One SDO upload, decoded by the EDS; a failure is a :class:`MasterError`."""
    return read_from(link.node, who(link), index, sub)


def read_from(node: canopen.RemoteNode, name: str, index: int, sub: int = 0) -> Any:
    """:func:`read` from any node (``name`` says which in the errors)."""
    try:
        return od_var(node.object_dictionary, index, sub).decode_raw(node.sdo.upload(index, sub))
    except canopen.SdoAbortedError as exc:
        raise MasterError(f"{name}: reading 0x{index:04X}:{sub:02X} refused: "
                          f"abort 0x{exc.code:08X} ({_abort_text(exc)})") from None
    except canopen.SdoCommunicationError as exc:
        raise MasterError(f"{name}: reading 0x{index:04X}:{sub:02X} failed: "
                          f"{exc}") from None
    except KeyError:
        raise MasterError(f"{name}: 0x{index:04X}:{sub:02X} is not in its EDS") from None


def download_block(link: JointLink, index: int, sub: int, data: bytes) -> None:
    """A large object by SDO block download (about one frame per 7 bytes, one answer per
    127 frames); a drive that has no block transfer gets a segmented one instead."""
    try:
        with link.node.sdo.open(index, sub, "wb", size=len(data),
                                block_transfer=True) as stream:
            stream.write(data)
    except canopen.SdoAbortedError as exc:
        if exc.code == 0x05040001:  # block transfer not supported: segmented
            write(link, index, sub, data)
            return
        raise MasterError(f"{who(link)} refused 0x{index:04X}:{sub:02X} "
                          f"({len(data)} bytes): abort 0x{exc.code:08X} "
                          f"({_abort_text(exc)})") from None
    except canopen.SdoCommunicationError as exc:
        raise MasterError(f"{who(link)} did not answer 0x{index:04X}:{sub:02X}: "
                          f"{exc}") from None


def map_pdo(link: JointLink, pdo: Pdo) -> None:
    """CiA 301 remapping: invalidate, clear, write entries, set count, validate."""
    write(link, pdo.comm, 1, PDO_INVALID | pdo.cob_id)
    write(link, pdo.comm, 2, pdo.transmission)
    write(link, pdo.mapping, 0, 0)
    words = pdo.mapping_words(link.caps)
    for i, e in enumerate(words, 1):
        write(link, pdo.mapping, i, e)
    write(link, pdo.mapping, 0, len(words))
    write(link, pdo.comm, 1, pdo.cob_id)


def configure(link: JointLink, cfg: RobotConfig) -> None:
    """The drive's configuration after its boot-up, in this order (a refusal stops it with a
    :class:`MasterError` naming the write)."""
    jc = link.cfg
    od = link.node.object_dictionary
    for sub, what in ((1, "vendor"), (2, "product code")):
        expected = od[0x1018][sub].default
        got = read(link, 0x1018, sub)
        if expected is not None and got != expected:
            raise MasterError(f"{who(link)}: identity {what} 0x{got:08X}, "
                              f"EDS {jc.eds.name} says 0x{expected:08X}")
    for pdo in link.layout.all():
        map_pdo(link, pdo)
    write(link, 0x1017, 0, cfg.node_heartbeat_ms)
    if cfg.drive_timeout_ms:
        write(link, 0x1016, 1, (cfg.master_node_id << 16) | cfg.drive_timeout_ms)
    write(link, 0x1006, 0, cfg.sync_period_us)
    if link.caps.has(0x60C2, 1) and link.caps.has(0x60C2, 2):
        value, exponent = interpolation_period(cfg.sync_period_us)
        write(link, 0x60C2, 1, value)
        write(link, 0x60C2, 2, exponent)
    if link.drive_tracks:
        l1, l2 = jc.limits
        w1, w2 = jc.tracks
        # widen first, so that every intermediate write keeps L1 < W1 < W2 < L2
        for sub, v in ((1, -1e9), (4, 1e9), (2, w1), (3, w2), (1, l1), (4, l2)):
            write(link, 0x2500, sub, v)
    for wr in jc.drive.startup_sdo:
        write(link, wr.ref.index, wr.ref.sub, wr.value)
    link.rated_torque = read(link, 0x6076) / 1000.0 if link.caps.has(0x6076) else 1.0
    link.reset_run_state()
