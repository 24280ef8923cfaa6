"""The drive's SDO server: canopen's SdoServer hardened against garbage.

Frames of the wrong length are ignored, segments outside a transfer are refused, a transfer's
target is checked before its first segment (an internal object does not exist: 0x06020000), a
segmented download is bounded (``MAX_TRANSFER``), block transfers check their CRC, and a
transfer with no request for ``SDO_TIMEOUT_S`` is aborted (0x05040000), so the server is free
again. The object store (``object_store.py``) owns the server and answers its reads and writes.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Callable
from typing import TYPE_CHECKING, Final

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

if TYPE_CHECKING:
    from firmware_model.object_store import ObjectStore

logger = logging.getLogger("firmware_model.object_store")  # (the log name it always had)

ABORT_NOT_IN_OD: Final = 0x06020000
ABORT_COMMAND: Final = 0x05040001
ABORT_OUT_OF_MEMORY: Final = 0x05040005
ABORT_CRC: Final = 0x05040004
ABORT_LENGTH: Final = 0x06070010
ABORT_TIMED_OUT: Final = 0x05040000
MAX_TRANSFER: Final = 65536  # largest segmented download the server buffers
# CiA 301 leaves the SDO server's time-out to the device: a transfer with no request for this
# long is aborted with 0x05040000 (SDO protocol timed out), and the server is free again
SDO_TIMEOUT_S: Final = 1.0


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

    def send_response(self, response: bytes | bytearray) -> None:
        self._last_response = response[0]
        self._send(self.tx_cobid, bytes(response))

    def abort(self, abort_code: int = 0x08000000) -> None:
        self._active = None
        super().abort(abort_code)
