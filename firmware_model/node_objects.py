"""The node's object bindings, made from the object map: what each read and write does.

``firmware_model/object_map.py`` names, per object, a getter (``read``) and a write action
(``write``); this module holds the code behind each name and binds them to a node's object
store. Every name in the map must be here and every name here must be in the map (checked when a
node is built, so the two cannot drift apart). Write actions run before the value is stored and
refuse it with an SDO abort; command actions are bound as commands (not replayed at a reset),
everything else as configuration (replayed with the restored value after every reset).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

from canopen.sdo import SdoAbortedError

from firmware_model import object_map
from firmware_model.cia402 import BRAKE_RELEASED_STATES
from firmware_model.drive_params import param_check
from firmware_model.hardware_monitors import COUNT, SOURCES
from firmware_model.modes.segment_table import DriveRefusalError
from firmware_model.object_store import ABORT_INVALID_VALUE, ABORT_STATE
from firmware_model.pdo import is_restricted
from firmware_model.segments import (
    TableError,
    decode_inertia_table,
    decode_location_table,
    encode_inertia_table,
    encode_location_table,
)

if TYPE_CHECKING:
    from firmware_model.emcy import EmcyProducer
    from firmware_model.nmt import HeartbeatConsumer
    from firmware_model.node import ServoNode
    from firmware_model.object_store import ObjectStore

logger = logging.getLogger("firmware_model.node")  # (the node's log, documented)

Getter = Callable[[], Any]
Action = Callable[[int, Any], None]


def _saturating(lo: int, hi: int) -> Callable[[float], int]:
    """The conversion of an actual value to an integer object of range [lo, hi]: rounded (half
    to even), saturated, NaN as 0 (every TPDO packs some, so comparisons rather than max/min
    calls)."""
    flo, fhi = float(lo), float(hi)

    def convert(x: float) -> int:
        if x != x:
            return 0
        if x >= fhi:
            return hi
        if x <= flo:
            return lo
        return round(x)

    return convert


_int32 = _saturating(-0x80000000, 0x7FFFFFFF)  # INTEGER32 (positions, velocities)
_int16 = _saturating(-0x8000, 0x7FFF)  # INTEGER16 (torque)


def getters(node: ServoNode, sub: int) -> dict[str, Getter]:
    """The live values by name (``sub``: the sub-index being bound, for arrays)."""
    def cpu() -> float:
        return node.drive.params.counts_per_unit

    def seg() -> Any:
        return node.drive.segments

    def position_actual() -> int:  # (in TPDO1 at every SYNC: no nested call)
        d = node.drive
        return _int32(d.position * d.params.counts_per_unit)

    def history() -> int:
        h = node.emcy.history
        return h[sub - 1] if sub <= len(h) else 0

    return {
        "statusword": lambda: node.drive.statusword
        | (0x8000 if node.monitors.tripped else 0),  # bit 15: a hardware monitor tripped
        "mode_display": lambda: node.drive.mode,
        "position_demand": lambda: _int32(node.drive.set_point * cpu()),
        "position_actual": position_actual,
        "velocity_actual": lambda: _int32(node.drive.velocity * cpu()),
        "torque_actual": lambda: _int16(
            node.drive.torque / node.drive.params.rated_torque * 1000.0),
        "following_error": lambda: _int32(node.drive.following_error * cpu()),
        "error_code": lambda: node.drive.error_code,
        "error_register": lambda: node.emcy.register,
        "error_count": lambda: len(node.emcy.history),
        "error_field": history,
        "joint_status": lambda: int(seg().joint_status),
        "location_segment": lambda: seg().follower.loc_index
        if seg().follower is not None else 0,
        "inertia_segment": lambda: seg().follower.in_index if seg().follower is not None else 0,
        "then_tag": lambda: seg().then_tag,
        "resting_point": lambda: seg().resting_point,
        "inertia_control": lambda: seg().inertia_control,
        "brake_status": lambda: int(node.drive.brake.state),
        "brake_output": lambda: 1 if node.drive.brake.engaged_command else 0,
        "location_count": lambda: len(seg().location_table),
        "inertia_count": lambda: len(seg().inertia_table),
        "location_table": lambda: encode_location_table(seg().location_table),
        "inertia_table": lambda: encode_inertia_table(seg().inertia_table),
        "monitors_tripped": lambda: node.monitors.tripped,
    }


def write_actions(node: ServoNode) -> dict[str, Action]:
    """The write actions by name (``pdo`` is the PDO engine's own)."""
    return communication_actions(node) | _drive_actions(node)


class CommunicationNode(Protocol):
    """What the CiA 301 communication objects' actions touch: any node with these members
    (the servo drive, the force/torque sensor of ``ft_sensor.py``) binds them."""

    store: ObjectStore
    emcy: EmcyProducer
    hb_consumer: HeartbeatConsumer
    sync_cob_id: int
    hb_period_us: int
    _next_hb_us: int
    now_us: int

    def monitor_sync(self, period_us: int) -> None: ...


def communication_actions(node: CommunicationNode) -> dict[str, Action]:
    """The write actions of 0x1003, 0x1005, 0x1006, 0x1014-0x1017 (CiA 301), by name."""
    s = node.store

    def sync_cob_id(sub: int, v: int) -> None:
        if v & 0x20000000 or (v & 0x7FF != 0x080 and is_restricted(v & 0x7FF)):
            raise SdoAbortedError(ABORT_INVALID_VALUE)
        node.sync_cob_id = v & 0x7FF

    def emcy_cob_id(sub: int, v: int) -> None:
        if v & 0x20000000 or is_restricted(v & 0x7FF):
            raise SdoAbortedError(ABORT_INVALID_VALUE)
        node.emcy.cob_id, node.emcy.enabled = v & 0x7FF, not v & 0x80000000

    def emcy_inhibit(sub: int, v: int) -> None:
        node.emcy.inhibit_us = v * 100

    def heartbeat_producer(sub: int, v: int) -> None:
        node.hb_period_us = v * 1000
        node._next_hb_us = node.now_us + node.hb_period_us

    def heartbeat_consumer(sub: int, v: int) -> None:
        entries = [s.value(0x1016, i) for i in (1, 2)]
        if sub in (1, 2):
            entries[sub - 1] = v
            ids = [(e >> 16) & 0x7F for e in entries if e & 0xFFFF and (e >> 16) & 0x7F]
            if len(ids) != len(set(ids)):
                raise SdoAbortedError(0x06040043)  # one node watched twice
        node.hb_consumer.configure(entries)

    def error_history(sub: int, v: int) -> None:
        if sub != 0 or v != 0:
            raise SdoAbortedError(ABORT_INVALID_VALUE)  # only "0" (clear) may be written
        node.emcy.history.clear()

    def cycle_period(sub: int, v: int) -> None:
        node.monitor_sync(v)

    return {
        "sync_cob_id": sync_cob_id, "cycle_period": cycle_period, "emcy_cob_id": emcy_cob_id,
        "emcy_inhibit": emcy_inhibit, "heartbeat_consumer": heartbeat_consumer,
        "heartbeat_producer": heartbeat_producer, "error_history": error_history,
    }


def _drive_actions(node: ServoNode) -> dict[str, Action]:
    def controlword(sub: int, v: int) -> None:
        node.sync_params()  # a set point takes the limits written just before it
        node.drive.write_controlword(v)

    def mode(sub: int, v: int) -> None:
        if v not in node.profile.modes:
            raise SdoAbortedError(ABORT_INVALID_VALUE)
        if node.drive.segments.follower is not None and v != node.drive.mode:
            raise SdoAbortedError(ABORT_STATE)  # a segment move is running
        node.drive.request_mode(v)

    def cpu() -> float:
        return node.drive.params.counts_per_unit

    def rated() -> float:
        return node.drive.params.rated_torque

    def target_position(sub: int, v: int) -> None:
        node.drive.set_target_position(v / cpu())

    def target_torque(sub: int, v: int) -> None:
        node.drive.target_torque = v / 1000.0 * rated()

    def torque_offset(sub: int, v: int) -> None:
        node.drive.torque_offset = v / 1000.0 * rated()

    def simulated_fault(v: int) -> None:
        node.drive.simulated_fault = v
        if v:
            node.drive.raise_fault(v)

    cap = node.store.value(0x2000)
    return {
        "controlword": controlword, "mode": mode, "target_position": target_position,
        "target_torque": target_torque, "torque_offset": torque_offset,
        "location_table": refusing(node, 0x2100, lambda v: node.drive.segments
                                   .load_location_table(decode_location_table(v, cap))),
        "inertia_table": refusing(node, 0x2200, lambda v: node.drive.segments
                                  .load_inertia_table(decode_inertia_table(v, cap))),
        "segment_control": refusing(node, 0x2300, lambda v: node.drive.segment_control(v)),
        "simulated_fault": refusing(node, 0x2700, simulated_fault),
        **_monitor_actions(node),
    }


def _monitor_actions(node: ServoNode) -> dict[str, Action]:
    """The hardware on-monitors' definitions (0x2800 + i, refused while monitor i is enabled)
    and their enabled bits (0x2810)."""
    def definition(i: int) -> Action:
        def action(sub: int, v: int) -> None:
            table = node.monitors
            if table.enabled & (1 << i):
                raise SdoAbortedError(ABORT_STATE)
            m = table.monitors[i]
            if sub == 1:
                if v and v not in SOURCES:
                    raise SdoAbortedError(ABORT_INVALID_VALUE)
                m.source = v
                m.read = node.store.getter(v, 0) if v else None
            elif sub == 2:
                m.comparison = v
            elif sub == 3:
                m.threshold = v
            elif sub == 4:
                m.action = v
        return action

    def enabled(sub: int, v: int) -> None:
        node.monitors.set_enabled(v)
        node.drive.hold_by_monitor(node.monitors.halting())

    return {"monitors_enabled": enabled,
            **{f"monitor_{i}": definition(i) for i in range(COUNT)}}


def refusing(node: ServoNode, index: int, fn: Callable[[Any], None]) -> Action:
    """``fn(value)`` handles writes to ``index``; its refusal is the SDO abort, and its reason
    (which the abort code cannot carry) goes to the log."""
    def action(sub: int, v: Any) -> None:
        try:
            fn(v)
        except (TableError, DriveRefusalError, ValueError) as exc:
            code = exc.abort_code if isinstance(exc, TableError) else \
                ABORT_STATE if isinstance(exc, DriveRefusalError) else ABORT_INVALID_VALUE
            logger.info("node %d: 0x%04X refused (abort 0x%08X): %s", node.id, index, code,
                        exc)
            raise SdoAbortedError(code) from None
    return action


def bind(node: ServoNode) -> None:
    """Bind every read and write of the object map to ``node``'s object store."""
    s = node.store
    actions = write_actions(node)
    by_sub: dict[int, dict[str, Getter]] = {0: getters(node, 0)}  # (only arrays need others)
    used_reads: set[str] = set()
    used_writes = {"pdo", "param"}
    for obj in object_map.objects():
        for sub, entry in obj.entries():
            if entry.read is not None:
                table = by_sub.get(sub)
                if table is None:
                    table = by_sub[sub] = getters(node, sub)
                s.live(obj.index, sub, table[entry.read])
                used_reads.add(entry.read)
        if obj.write in (None, "pdo"):
            continue  # stored as written; or the PDO engine's (it binds its own)
        if obj.write == "param":
            s.on_write(obj.index, _param_action(node, obj))
        else:
            s.on_write(obj.index, actions[obj.write], config=not obj.command)
            used_writes.add(obj.write)
    stray = (set(by_sub[0]) - used_reads) | (set(actions) - used_writes)
    if stray:
        raise RuntimeError(f"bindings not in the object map: {sorted(stray)}")


def _param_action(node: ServoNode, obj: object_map.Obj) -> Action:
    check = param_check(obj.index)

    def action(sub: int, v: Any) -> None:
        if isinstance(v, float) and not math.isfinite(v):
            raise SdoAbortedError(ABORT_INVALID_VALUE)
        if obj.locked and node.drive.sm.state in BRAKE_RELEASED_STATES:
            raise SdoAbortedError(ABORT_STATE)  # CiA 402: configuration not allowed now
        if check is not None:
            check(node.store.value, sub, v)
        node.params_dirty = True

    return action


def command_objects() -> frozenset[int]:
    """Objects a drive's stored commissioning may not contain."""
    return frozenset(o.index for o in object_map.objects() if o.command)
