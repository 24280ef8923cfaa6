"""The node's object dictionary at run time, built on canopen's LocalNode and SdoServer.

canopen's ``LocalNode`` already stores values per (index, sub-index), checks existence,
access and length, and calls read/write callbacks; its ``SdoServer`` speaks expedited and
segmented SDO. This module adds what a drive needs on top:

* one write path for every writer (SDO, RPDO, the node itself): value range from the EDS
  (LowLimit/HighLimit -> 0x06090032/0x06090031), then the object's handler, which may refuse
  with an abort code and so leave the old value in place;
* live objects whose value is read from the drive when asked (statusword, position actual);
* resets that restore the EDS defaults (reset node) or the communication area only
  (reset communication), then replay the stored configuration into the drive;
* its SDO server (``sdo_server.py``), hardened against garbage;
* internal objects (``hidden``): the drive's own parameters that its profile keeps off the
  bus. They are stored and written like any other, but an SDO transfer naming one is aborted
  with 0x06020000 (object does not exist), as is a PDO mapping entry (``find_public``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any, Final

import canopen
from canopen.objectdictionary import ODVariable
from canopen.sdo import SdoAbortedError

from firmware_model.sdo_server import (  # (re-exported: the SDO facts the store's users need)
    ABORT_COMMAND,
    ABORT_CRC,
    ABORT_LENGTH,
    ABORT_NOT_IN_OD,
    ABORT_OUT_OF_MEMORY,
    ABORT_TIMED_OUT,
    MAX_TRANSFER,
    SDO_TIMEOUT_S,
    DriveSdoServer,
)
from hal_hil.decode.values import STRUCT_CODES as _DECODER_STRUCT_CODES

logger = logging.getLogger(__name__)

ABORT_WRITE_READ_ONLY: Final = 0x06010002
ABORT_SUBINDEX: Final = 0x06090011
ABORT_VALUE_TOO_HIGH: Final = 0x06090031
ABORT_VALUE_TOO_LOW: Final = 0x06090032
ABORT_INVALID_VALUE: Final = 0x06090030
ABORT_MAX_LESS_MIN: Final = 0x06090036
ABORT_STATE: Final = 0x08000022

Handler = Callable[[int, Any], None]
Getter = Callable[[], Any]

# struct codes of the fixed-size CiA 301 types, for PDO packing (one table with the host's
# decoder); a variable without a data type (None) has none.
STRUCT_CODES: dict[int | None, str] = {t: c for t, c in _DECODER_STRUCT_CODES.items()}


def is_communication_object(index: int) -> bool:
    """CiA 301's communication profile area, the part a reset communication restores."""
    return 0x1000 <= index <= 0x1FFF


class ObjectStore(canopen.LocalNode):
    """A LocalNode whose writes go through drive handlers and whose resets follow CiA 301."""

    def __init__(self, node_id: int, od: canopen.ObjectDictionary,
                 send: Callable[[int, bytes], None], hidden: frozenset[int] = frozenset()
                 ) -> None:
        super().__init__(node_id, od)
        self.hidden = hidden  # internal objects: off the bus (SDO and PDO mapping)
        # LocalNode wires its own NmtSlave/heartbeat thread to 0x1017; this node does NMT and
        # heartbeat itself in virtual time, so drop that callback.
        self._write_callbacks.clear()
        # (LocalNode's SdoServer replaced; held typed as well, for what only this server has)
        self.drive_sdo = DriveSdoServer(0x600 + node_id, 0x580 + node_id, self, send)
        self.sdo = self.drive_sdo
        self._handlers: dict[int, Handler] = {}  # per object: it gets the sub-index
        self._getters: dict[tuple[int, int], Getter] = {}
        self._config: list[int] = []
        self.stored: dict[tuple[int, int], Any] = {}  # the drive's non-volatile parameters
        self.add_read_callback(self._on_read)
        self.add_write_callback(self._on_write)

    # ---- registration ----------------------------------------------------------------------
    def live(self, index: int, subindex: int, getter: Getter) -> None:
        """The object's value is ``getter()`` whenever it is read (SDO upload or TPDO)."""
        self._getters[(index, subindex)] = getter
        self.live_version += 1  # (what a PDO compiled before reads may have changed)

    live_version = 0

    def on_write(self, index: int, handler: Handler, config: bool = True) -> None:
        """Call ``handler(subindex, value)`` before a write is stored; it may raise
        ``SdoAbortedError`` to refuse it. ``config`` handlers are replayed after a reset with the
        restored values, so they must be idempotent; command objects pass ``config=False``."""
        self._handlers[index] = handler
        if config:
            self._config.append(index)

    def live_indices(self) -> set[int]:
        """The objects with a live sub-index: their values do not follow from what is stored."""
        return {index for index, _ in self._getters}

    def getter(self, index: int, subindex: int) -> Getter:
        """A fast reader of the object's current value (for PDO packing)."""
        live = self._getters.get((index, subindex))
        if live is not None:
            return live
        return lambda: self.value(index, subindex)

    # ---- access -------------------------------------------------------------------------------
    def find(self, index: int, subindex: int) -> ODVariable:
        return self._find_object(index, subindex)

    def find_public(self, index: int, subindex: int) -> ODVariable:
        """``find`` for the bus's view: an internal object does not exist (0x06020000)."""
        if index in self.hidden:
            raise SdoAbortedError(ABORT_NOT_IN_OD)
        return self._find_object(index, subindex)

    def check_writable(self, index: int, subindex: int) -> None:
        if not self.find(index, subindex).writable:
            raise SdoAbortedError(ABORT_WRITE_READ_ONLY)

    def value(self, index: int, subindex: int = 0) -> Any:
        obj = self._find_object(index, subindex)
        return obj.decode_raw(self.get_data(index, subindex))

    def write(self, index: int, subindex: int, value: Any) -> None:
        """Write a value through the full path (checks + handler), as an SDO client would."""
        obj = self._find_object(index, subindex)
        self.set_data(index, subindex, obj.encode_raw(value), check_writable=True)

    def set_local(self, index: int, subindex: int, value: Any) -> None:
        """The drive updates one of its own (usually read-only) objects: no checks, no handler."""
        obj = self._find_object(index, subindex)
        self.data_store.setdefault(index, {})[subindex] = obj.encode_raw(value)

    def _find_object(self, index: int, subindex: int) -> ODVariable:
        """Like LocalNode's, but strict about sub-indices: a plain variable has only 0, and an
        array only the sub-indices its EDS lists (canopen would invent any other)."""
        if index not in self.object_dictionary:
            raise SdoAbortedError(ABORT_NOT_IN_OD)
        obj = self.object_dictionary[index]
        if isinstance(obj, ODVariable):
            if subindex != 0:
                raise SdoAbortedError(ABORT_SUBINDEX)
            return obj
        if subindex not in obj.subindices:
            raise SdoAbortedError(ABORT_SUBINDEX)
        return obj.subindices[subindex]

    def _on_read(self, index: int, subindex: int, od: ODVariable) -> Any:
        getter = self._getters.get((index, subindex))
        return getter() if getter is not None else None

    def _on_write(self, index: int, subindex: int, od: ODVariable, data: bytes | bytearray
                  ) -> None:
        self._accept(index, subindex, od, od.decode_raw(bytes(data)))

    def _accept(self, index: int, subindex: int, od: ODVariable, value: Any) -> None:
        """Every write's checks beyond its length (SDO, PDO, commissioning): the EDS limits,
        then the drive's handler, which may refuse it. Raises the SDO abort."""
        if isinstance(value, int) and not isinstance(value, bool):
            if od.min is not None and value < od.min:
                raise SdoAbortedError(ABORT_VALUE_TOO_LOW)
            if od.max is not None and value > od.max:
                raise SdoAbortedError(ABORT_VALUE_TOO_HIGH)
        handler = self._handlers.get(index)
        if handler is not None:
            handler(subindex, value)

    def pdo_writer(self, index: int, subindex: int) -> Callable[[Any, bytes], None]:
        """A writer for one mapped RPDO entry, made when the PDO is compiled: it takes the
        value (the PDO's precompiled struct unpacked it) and its bytes, and writes them as
        :meth:`set_data` would (the same :meth:`_accept`, then the store), without looking the
        object up again on every frame."""
        od = self._find_object(index, subindex)
        accept, store = self._accept, self.data_store

        def write(value: Any, raw: bytes) -> None:
            accept(index, subindex, od, value)
            entries = store.get(index)
            if entries is None:
                entries = store[index] = {}
            entries[subindex] = raw

        return write

    # ---- resets ---------------------------------------------------------------------------------
    def reset(self, communication_only: bool) -> None:
        """Restore EDS defaults (all objects, or 0x1000-0x1FFF) and the stored parameters; an
        SDO transfer in progress ends with it."""
        self.drive_sdo.forget()
        if communication_only:
            for index in [i for i in self.data_store if is_communication_object(i)]:
                del self.data_store[index]
        else:
            self.data_store.clear()
        for (index, subindex), value in self.stored.items():
            if communication_only and not is_communication_object(index):
                continue
            self.set_local(index, subindex, value)
        self.replay_config(communication_only)

    def replay_config(self, communication_only: bool = False) -> None:
        """Feed every configuration handler its object's present value."""
        for index in self._config:
            if communication_only and not is_communication_object(index):
                continue
            obj = self.object_dictionary[index]
            subs = [0] if isinstance(obj, ODVariable) else list(obj.subindices)
            for s in subs:
                try:
                    self._handlers[index](s, self.value(index, s))
                except SdoAbortedError as exc:  # a restored value the drive cannot take now
                    logger.warning("restoring 0x%04X:%02X refused: %s", index, s, exc)


__all__ = ["ABORT_COMMAND", "ABORT_CRC", "ABORT_INVALID_VALUE", "ABORT_LENGTH",
           "ABORT_MAX_LESS_MIN", "ABORT_NOT_IN_OD", "ABORT_OUT_OF_MEMORY", "ABORT_STATE",
           "ABORT_SUBINDEX", "ABORT_TIMED_OUT", "ABORT_VALUE_TOO_HIGH", "ABORT_VALUE_TOO_LOW",
           "ABORT_WRITE_READ_ONLY", "MAX_TRANSFER", "SDO_TIMEOUT_S", "STRUCT_CODES",
           "DriveSdoServer", "ObjectStore", "is_communication_object"]
