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
* an SDO server hardened against garbage: frames of the wrong length are ignored, segments
  outside a transfer are refused, and a transfer's target is checked before its first segment;
* internal objects (``hidden``): the drive's own parameters that its profile keeps off the
  bus. They are stored and written like any other, but an SDO transfer naming one is aborted
  with 0x06020000 (object does not exist), as is a PDO mapping entry (``find_public``).
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Callable
from typing import Any

import canopen
from canopen import objectdictionary as odmod
from canopen.objectdictionary import ODVariable
from canopen.sdo import SdoAbortedError, SdoServer
from canopen.sdo.base import CrcXmodem
from canopen.sdo.constants import (
    REQUEST_BLOCK_DOWNLOAD,
    REQUEST_BLOCK_UPLOAD,
    REQUEST_DOWNLOAD,
    REQUEST_SEGMENT_DOWNLOAD,
    REQUEST_SEGMENT_UPLOAD,
    REQUEST_UPLOAD,
)

logger = logging.getLogger(__name__)

ABORT_WRITE_READ_ONLY = 0x06010002
ABORT_NOT_IN_OD = 0x06020000
ABORT_SUBINDEX = 0x06090011
ABORT_VALUE_TOO_HIGH = 0x06090031
ABORT_VALUE_TOO_LOW = 0x06090032
ABORT_INVALID_VALUE = 0x06090030
ABORT_MAX_LESS_MIN = 0x06090036
ABORT_STATE = 0x08000022
ABORT_COMMAND = 0x05040001
ABORT_OUT_OF_MEMORY = 0x05040005
ABORT_CRC = 0x05040004
ABORT_LENGTH = 0x06070010
ABORT_TIMED_OUT = 0x05040000
MAX_TRANSFER = 65536  # largest segmented download the server buffers
# CiA 301 leaves the SDO server's time-out to the device: a transfer with no request for this
# long is aborted with 0x05040000 (SDO protocol timed out), and the server is free again
SDO_TIMEOUT_S = 1.0

Handler = Callable[[int, Any], None]
Getter = Callable[[], Any]

# struct codes of the fixed-size CiA 301 types, for PDO packing.
STRUCT_CODES = {
    odmod.BOOLEAN: "?", odmod.INTEGER8: "b", odmod.UNSIGNED8: "B", odmod.INTEGER16: "h",
    odmod.UNSIGNED16: "H", odmod.INTEGER32: "i", odmod.UNSIGNED32: "I", odmod.REAL32: "f",
    odmod.INTEGER64: "q", odmod.UNSIGNED64: "Q", odmod.REAL64: "d",
}


# client commands that name an object (index, sub-index in bytes 1-3)
_INITIATES = (REQUEST_UPLOAD, REQUEST_DOWNLOAD, REQUEST_BLOCK_UPLOAD, REQUEST_BLOCK_DOWNLOAD)


class DriveSdoServer(SdoServer):
    """canopen's SDO server, with a drive's robustness against malformed requests."""

    def __init__(self, rx_cobid: int, tx_cobid: int, node: ObjectStore,
                 send: Callable[[int, bytes], None]) -> None:
        super().__init__(rx_cobid, tx_cobid, node)
        self._send = send
        self._index = 0
        self._subindex = 0
        self._active: str | None = None  # "download" / "upload" while segmented
        self._last_response = 0
        self._expected: int | None = None  # size a segmented download announced

    def forget(self) -> None:
        """Drop any transfer in progress, silently (NMT reset node / reset communication: the
        SDO server starts afresh, CiA 301 7.2.8.2.2.1)."""
        self._active = None
        self._buffer = None
        self._expected = None
        self._toggle = 0

    _last_request_s = 0.0

    @property
    def busy(self) -> bool:
        """A segmented or block transfer is open (the node then watches its time-out)."""
        return self._active is not None

    def check_timeout(self, now_s: float) -> None:
        """Abort a transfer whose client has been silent for ``SDO_TIMEOUT_S``."""
        if self._active is not None and now_s - self._last_request_s > SDO_TIMEOUT_S:
            self.abort(ABORT_TIMED_OUT)

    def on_request(self, can_id: int, data: bytes, timestamp: float) -> None:
        if len(data) != 8:
            return  # CiA 301: SDO frames have DLC 8; anything else is not an SDO request
        self._last_request_s = timestamp
        if self._active == "block":
            self._block_segment(data)
            return
        if self._active == "block end":
            self._block_end(data)
            return
        ccs = data[0] & 0xE0
        if self._node.hidden and ccs in _INITIATES and not (
                ccs == REQUEST_BLOCK_DOWNLOAD and data[0] & 0x01):  # (block end: no index)
            index, subindex = struct.unpack_from("<HB", data, 1)
            if index in self._node.hidden:  # internal: not in the public dictionary
                self._index, self._subindex = index, subindex
                self.abort(ABORT_NOT_IN_OD)
                return
        if (ccs == REQUEST_SEGMENT_DOWNLOAD and self._active != "download") \
                or (ccs == REQUEST_SEGMENT_UPLOAD and self._active != "upload"):
            self.abort(ABORT_COMMAND)  # a segment outside any transfer
            return
        if ccs == REQUEST_DOWNLOAD:
            _, index, subindex = struct.unpack_from("<BHB", data)
            self._index, self._subindex = index, subindex
            self._expected = None
            if not data[0] & 0x02 and data[0] & 0x01:  # segmented, size indicated
                self._expected = struct.unpack_from("<I", data, 4)[0]
            try:
                self._node.check_writable(index, subindex)
                if self._expected is not None and self._expected > MAX_TRANSFER:
                    raise SdoAbortedError(ABORT_OUT_OF_MEMORY)
            except SdoAbortedError as exc:
                self.abort(exc.code)
                return
        if ccs == REQUEST_SEGMENT_DOWNLOAD:
            total = len(self._buffer) + 7 - ((data[0] >> 1) & 0x7)
            if total > MAX_TRANSFER:
                self.abort(ABORT_OUT_OF_MEMORY)
                return
            if data[0] & 0x01 and self._expected is not None and total != self._expected:
                self.abort(ABORT_LENGTH)  # fewer or more bytes than the initiate announced
                return
        self._last_response = 0
        super().on_request(can_id, data, timestamp)
        r = self._last_response
        if r & 0xE0 == 0x80:  # aborted (by us), or the client's abort request
            self._active = None
        elif ccs == REQUEST_DOWNLOAD:
            self._active = None if data[0] & 0x02 else "download"
        elif ccs == REQUEST_SEGMENT_DOWNLOAD:
            self._active = None if data[0] & 0x01 else "download"
        elif ccs == REQUEST_UPLOAD:
            self._active = None if r & 0x02 else "upload"
        elif ccs == REQUEST_SEGMENT_UPLOAD:
            self._active = None if r & 0x01 else "upload"
        elif ccs == REQUEST_BLOCK_UPLOAD:  # switched to a plain upload: segmented if no 0x02
            self._active = "upload" if r & 0xE0 == 0x40 and not r & 0x02 else None
        elif ccs != REQUEST_BLOCK_DOWNLOAD:  # (block_download keeps its own state)
            self._active = None

    # ---- block upload (CiA 301 7.2.4.3.10): not supported --------------------------------------
    def block_upload(self, data: bytes) -> None:
        """canopen's server answers every block upload as a plain upload. CiA 301 lets a server
        switch protocols only when the client allows it: protocol switch threshold (byte 5)
        non-zero and the object no larger than it; else this server, which has no block
        upload, aborts with 0x05040001 (command specifier not valid)."""
        command, index, subindex, blksize, pst = struct.unpack_from("<BHBBB", data)
        self._index, self._subindex = index, subindex
        if command & 0x03 or not 1 <= blksize <= 127:  # a sub-command or size of a
            self.abort(ABORT_COMMAND)                     # transfer that does not exist
            return
        if pst:
            try:
                size = len(self._node.get_data(index, subindex, check_readable=True))
            except SdoAbortedError as exc:
                self.abort(exc.code)
                return
            if size <= pst:
                self.init_upload(data)
                return
        self.abort(ABORT_COMMAND)

    # ---- block download (CiA 301 7.2.4.3.9): canopen's server has none -----------------------
    BLKSIZE = 127

    def block_download(self, data: bytes) -> None:
        """Initiate: check the target, answer with our block size (CRC supported)."""
        command, index, subindex = struct.unpack_from("<BHB", data)
        self._index, self._subindex = index, subindex
        if command & 0x01:  # an end request outside a transfer
            self.abort(ABORT_COMMAND)
            return
        try:
            self._node.check_writable(index, subindex)
        except SdoAbortedError as exc:
            self.abort(exc.code)
            return
        self._expected = struct.unpack_from("<I", data, 4)[0] if command & 0x02 else None
        if self._expected is not None and self._expected > MAX_TRANSFER:
            self.abort(ABORT_OUT_OF_MEMORY)
            return
        self._block_crc = bool(command & 0x04)
        self._buffer = bytearray()
        self._seq = 0
        response = bytearray(8)
        struct.pack_into("<BHBB", response, 0, 0xA4, index, subindex, self.BLKSIZE)
        self.send_response(response)
        self._active = "block"

    def _block_segment(self, data: bytes) -> None:
        if data[0] == 0x80:  # the client aborts (sequence number 0 does not exist)
            self._active = None
            return
        seq, last = data[0] & 0x7F, data[0] & 0x80
        if seq == self._seq + 1:  # in sequence: keep it; out of sequence: ignore it
            self._seq = seq
            self._buffer.extend(data[1:8])
            if len(self._buffer) > MAX_TRANSFER + 7:
                self.abort(ABORT_OUT_OF_MEMORY)
                return
        if seq == self.BLKSIZE or last:
            ack = bytes([0xA2, self._seq, self.BLKSIZE, 0, 0, 0, 0, 0])
            complete = last and self._seq == seq
            self._seq = 0
            self._active = "block end" if complete else "block"
            self._send(self.tx_cobid, ack)

    def _block_end(self, data: bytes) -> None:
        self._active = None
        if data[0] & 0xE3 != 0xC1:
            self.abort(ABORT_COMMAND)
            return
        unused = (data[0] >> 2) & 0x7
        if unused:
            del self._buffer[-unused:]
        if len(self._buffer) > MAX_TRANSFER:  # (the segments may carry 7 bytes of padding)
            self.abort(ABORT_OUT_OF_MEMORY)
            return
        if self._block_crc:
            crc = CrcXmodem()
            crc.process(bytes(self._buffer))
            if crc.final() != struct.unpack_from("<H", data, 1)[0]:
                self.abort(ABORT_CRC)
                return
        if self._expected is not None and len(self._buffer) != self._expected:
            self.abort(ABORT_LENGTH)
            return
        try:
            # (writable: checked at the initiate, which is where CiA 301 refuses a write)
            self._node.set_data(self._index, self._subindex, bytes(self._buffer))
        except SdoAbortedError as exc:
            self.abort(exc.code)
            return
        self._send(self.tx_cobid, bytes([0xA1, 0, 0, 0, 0, 0, 0, 0]))

    def send_response(self, response: bytes) -> None:
        self._last_response = response[0]
        self._send(self.tx_cobid, bytes(response))

    def abort(self, abort_code: int = 0x08000000) -> None:
        self._active = None
        super().abort(abort_code)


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
        self.sdo = DriveSdoServer(0x600 + node_id, 0x580 + node_id, self, send)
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

    def _on_write(self, index: int, subindex: int, od: ODVariable, data: bytes) -> None:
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
            store.setdefault(index, {})[subindex] = raw

        return write

    # ---- resets ---------------------------------------------------------------------------------
    def reset(self, communication_only: bool) -> None:
        """Restore EDS defaults (all objects, or 0x1000-0x1FFF) and the stored parameters; an
        SDO transfer in progress ends with it."""
        self.sdo.forget()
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
