"""The wrist force/torque sensor: a CiA 301 node of its own, beside the drives on the bus.

A real wrist F/T sensor is its own CANopen device (it sits between the last joint and the tool
and has its own node id); the host watches it, starts it and reads its two synchronous TPDOs
as it reads a drive's. This node is built from the drive's own CiA 301 pieces, not copies of
them: canopen's object dictionary and the hardened SDO server (``object_store.py``), the PDO
engine (``pdo.py``, with two TPDOs and no RPDO), NMT and the heartbeat consumer (``nmt.py``),
EMCY with 0x1001/0x1003 (``emcy.py``) and the communication objects' actions
(``node_objects.communication_actions``). Its dictionary is ``configs/ft_sensor.eds``, rendered
from ``ft_sensor_objects.py``; docs/ft-sensor.md has every object.

Measurement: at each SYNC (pre-operational or operational) the node samples ``wrench()`` once
(Fx, Fy, Fz in N, Tx, Ty, Tz in N m, sensor frame), subtracts the tare 0x2A11 and scales by the
resolution 0x2A10 into 0x7130:01..06 (INTEGER16, rounded to nearest, ties to even). Both TPDOs
of that SYNC carry that one sample, so force and torque are always of the same instant. Beyond
+-32767 counts a value saturates at +-32767 and its AI status 0x6150 says positive (0x03) or
negative (0x05) overload; the first axis to saturate raises EMCY 0xFF30 (manufacturer byte 0:
the saturated axes, bit i = axis i), and the error reset EMCY 0x0000 follows once every axis is
back in range. A NaN reads 0 with status 0x01 (not valid).

Like ``ServoNode`` it is driven from outside: ``on_frame`` for every received frame, ``tick``
once per servo period (default 1 ms: heartbeat, SYNC and SDO time-outs), ``transmit`` for what
it sends. It never imports MuJoCo: the wrench comes from a callable.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Final

from can import BusState
from canopen.sdo import SdoAbortedError

from firmware_model.cia301_node import Cia301Node, Transmit
from firmware_model.emcy import EmcyProducer, register_bits_for
from firmware_model.ft_sensor_objects import (
    AXES,
    FT_EDS_NAME,
    FULL_SCALE,
    RESOLUTION,
    TARE,
    TPDOS,
    objects,
)
from firmware_model.nmt import (
    NEVER,
    SYNC_STATES,
)
from firmware_model.node_objects import communication_actions
from firmware_model.object_store import ABORT_INVALID_VALUE, ObjectStore
from firmware_model.pdo import PdoEngine
from hal_hil.drives import load_dictionary
from hal_hil.project import CONFIGS

FT_EDS: Final = CONFIGS / FT_EDS_NAME

EMCY_SATURATED: Final = 0xFF30  # manufacturer-specific: a process value beyond +-32767 counts
EMCY_HEARTBEAT: Final = 0x8130
EMCY_SYNC_LOST: Final = 0xFF10  # no SYNC within 2 x 0x1006 (as the drive's)
EMCY_CAN_PASSIVE: Final = 0x8120
EMCY_BUS_OFF_RECOVERED: Final = 0x8140

STATUS_NOT_VALID: Final = 0x01  # 0x6150 bits (CiA 404 AI status)
STATUS_POSITIVE_OVERLOAD: Final = 0x02
STATUS_NEGATIVE_OVERLOAD: Final = 0x04

# the conditions that hold error register bits until they end (bit -> its EMCY code)
_SATURATION: Final = 1
_HEARTBEAT: Final = 2
_CAN: Final = 4

_LIMIT: Final = FULL_SCALE + 0.5  # a scaled value at or beyond this rounds past full scale

Wrench = Callable[[], Sequence[float]]


class ForceTorqueNode(Cia301Node):
    """A six-axis force/torque sensor node (CiA 301; CiA 404 analog inputs)."""

    def __init__(self, node_id: int, wrench: Wrench, transmit: Transmit | None = None, *,
                 eds: str | Path | None = None, servo_period_us: int = 1000) -> None:
        super().__init__(node_id, transmit, servo_period_us)
        self.node_id = node_id
        self.wrench = wrench
        self.od = load_dictionary(eds or FT_EDS, node_id)
        self.store = ObjectStore(node_id, self.od, self._send)
        self.emcy = EmcyProducer(self._send)
        self.emcy.cob_id = 0x80 + node_id
        self.pdo = PdoEngine(self.store, self._send, self._emcy_warning, rpdos=0,
                             tpdos=len(TPDOS))
        self.counts = [0] * len(AXES)  # 0x7130:01..06, the last SYNC's sample
        self.status = [0] * len(AXES)  # 0x6150:01..06
        self.bias = [0.0] * len(AXES)  # 0x2A11:01..06
        self.saturated = 0  # bit i: axis i saturated in the last sample
        self.samples = 0  # SYNCs sampled since power-on
        self.force_resolution = 1.0  # N per count (0x2A10:01, from the dictionary)
        self.torque_resolution = 1.0  # N m per count (0x2A10:02)
        self._errors = 0  # _SATURATION | _HEARTBEAT | _CAN: what holds 0x1001 bits
        self._bind()

    # ---- object bindings ----------------------------------------------------------------------
    def _bind(self) -> None:
        s = self.store
        actions = communication_actions(self) | {"tare": self._tare, "tare_now": self._tare_now}
        for obj in objects():
            for sub, entry in obj.entries():
                if entry.read is not None:
                    s.live(obj.index, sub, self._getter(entry.read, sub))
            if obj.write in (None, "pdo"):
                continue  # stored as written; or the PDO engine's own
            s.on_write(obj.index, actions[str(obj.write)], config=not obj.command)

    def _getter(self, name: str, sub: int) -> Callable[[], Any]:
        i = sub - 1
        if name == "pv":
            return lambda: self.counts[i]
        if name == "ai_status":
            return lambda: self.status[i]
        if name == "error_register":
            return lambda: self.emcy.register
        if name == "error_count":
            return lambda: len(self.emcy.history)
        if name == "error_field":
            return lambda: self.emcy.history[i] if i < len(self.emcy.history) else 0
        if name == "tare_command":
            return lambda: 0
        raise RuntimeError(f"ft sensor: no getter {name!r}")

    def _tare(self, sub: int, value: Any) -> None:
        """0x2A11 written (or restored): the bias of one axis, in N or N m."""
        if 1 <= sub <= len(AXES):
            if not math.isfinite(value):
                raise SdoAbortedError(ABORT_INVALID_VALUE)
            self.bias[sub - 1] = float(value)

    def _tare_now(self, sub: int, value: Any) -> None:
        """0x2A12 = 1: the wrench now becomes the bias (0x2A11), so the sensor reads zero."""
        if value != 1:
            return
        w = self._read_wrench()
        if w is None or not all(math.isfinite(x) for x in w):
            raise SdoAbortedError(ABORT_INVALID_VALUE)  # nothing valid to tare on
        for i, x in enumerate(w):
            self.bias[i] = x
            self.store.set_local(TARE, i + 1, x)

    # ---- life cycle ---------------------------------------------------------------------------
    def power_off(self) -> None:
        """Power lost: the node goes dark at once (it has nothing to make safe)."""
        self.powered = False

    def _reset_application(self) -> None:
        self.bias = [0.0] * len(AXES)
        self._errors = 0
        self.counts = [0] * len(AXES)
        self.status = [0] * len(AXES)
        self.saturated = 0
        self.samples = 0

    def _after_reset(self) -> None:
        self.force_resolution = float(self.store.value(RESOLUTION, 1))
        self.torque_resolution = float(self.store.value(RESOLUTION, 2))

    # ---- frames in ----------------------------------------------------------------------------
    def sync_received(self) -> None:
        """SYNC: sample the wrench (what the TPDOs of this SYNC carry); re-arm 0x1006."""
        if self.nmt.state not in SYNC_STATES:
            return
        self.pdo.compile()
        self._arm_sync_monitor()
        self.sample()

    # ---- the measurement ------------------------------------------------------------------------
    def _read_wrench(self) -> list[float] | None:
        w = self.wrench()
        if len(w) != len(AXES):
            return None
        return [float(x) for x in w]

    def sample(self) -> None:
        """Take one sample into 0x7130 / 0x6150 and report a change of saturation."""
        w = self._read_wrench()
        mask = 0
        for i in range(len(AXES)):
            if w is None:
                self.counts[i], self.status[i] = 0, STATUS_NOT_VALID
                continue
            res = self.force_resolution if i < 3 else self.torque_resolution
            x = (w[i] - self.bias[i]) / res
            if x != x:
                self.counts[i], self.status[i] = 0, STATUS_NOT_VALID
            elif x >= _LIMIT:
                self.counts[i] = FULL_SCALE
                self.status[i] = STATUS_NOT_VALID | STATUS_POSITIVE_OVERLOAD
                mask |= 1 << i
            elif x <= -_LIMIT:
                self.counts[i] = -FULL_SCALE
                self.status[i] = STATUS_NOT_VALID | STATUS_NEGATIVE_OVERLOAD
                mask |= 1 << i
            else:
                self.counts[i], self.status[i] = round(x), 0
        self.samples += 1
        old, self.saturated = self.saturated, mask
        if mask & ~old:  # an axis has just saturated
            self._errors |= _SATURATION
            self.emcy.emit(EMCY_SATURATED, self.now_us, info=bytes((mask,)))
        elif old and not mask:
            self._error_gone(_SATURATION)

    # ---- time ---------------------------------------------------------------------------------
    def tick(self) -> None:
        """One servo period: heartbeat producer and consumer, SDO time-out, SYNC monitor,
        event-driven TPDOs (if a master configured any)."""
        if not self.powered:
            return
        now = self.now_us = self.now_us + self.servo_period_us
        self._communication_timers(now)
        self._event_tpdos(now)

    def _heartbeat_lost(self) -> None:
        self._errors |= _HEARTBEAT
        self.emcy.emit(EMCY_HEARTBEAT, self.now_us)

    def _heartbeat_back(self) -> None:
        self._error_gone(_HEARTBEAT)

    def _sync_lost(self) -> None:
        self._sync_due_us = NEVER  # reported once; the next SYNC re-arms it
        self.emcy.warn(EMCY_SYNC_LOST, self.now_us)

    # ---- CAN controller error state (as ServoNode.can_state_changed, without a drive) --------
    def can_state_changed(self, state: BusState) -> None:
        """Error passive: EMCY 0x8120; back from bus-off: EMCY 0x8140; error active again: the
        error reset (unless another error remains)."""
        old, self.can_state = self.can_state, state
        if state is old or state is BusState.ERROR:
            return
        if old is BusState.ERROR:
            self._errors |= _CAN
            self.emcy.emit(EMCY_BUS_OFF_RECOVERED, self.now_us)
        elif state is BusState.PASSIVE:
            self._errors |= _CAN
            self.emcy.emit(EMCY_CAN_PASSIVE, self.now_us)
            return
        self._error_gone(_CAN)

    # ---- errors and frames out ----------------------------------------------------------------
    def _error_gone(self, which: int) -> None:
        """One condition ended: the error reset EMCY, with the register of what remains."""
        if not self._errors & which:
            return
        self._errors &= ~which
        remaining = 0
        if self._errors & _SATURATION:
            remaining |= register_bits_for(EMCY_SATURATED)
        if self._errors & (_HEARTBEAT | _CAN):
            remaining |= register_bits_for(EMCY_HEARTBEAT)
        self.emcy.clear(self.now_us, remaining)


__all__ = ["EMCY_SATURATED", "FT_EDS", "ForceTorqueNode"]
