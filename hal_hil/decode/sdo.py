"""One node's SDO traffic (CiA 301 7.2.4), reassembled: expedited, segmented and block
transfers in both directions, and aborts.

Each frame gets a :class:`SdoStep` (a text and fields); the frame that completes a transfer
(the server's confirmation of a download, the last data of an upload) also carries ``done`` =
(service, index, sub, raw bytes), which the decoder applies (PDO configuration, statusword). A
download counts only once the server confirmed it: an aborted write leaves the decoder's view
of the node unchanged, as it leaves the node.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass, field
from typing import Any

from hal_hil.decode.tables import abort_meaning
from hal_hil.decode.values import NodeDictionary, jsonable

_HEAD = struct.Struct("<BHB")
_U32 = struct.Struct("<I")


@dataclass(slots=True)
class SdoStep:
    text: str
    fields: dict[str, Any]
    done: tuple[str, int, int, bytes] | None = None


@dataclass(slots=True)
class _Transfer:
    service: str  # write | read
    mode: str  # expedited | segmented | block
    index: int
    sub: int
    size: int | None = None
    data: bytes | bytearray = field(default_factory=bytearray)
    toggle: int = 0
    last: bool = False  # the segment with the "no more" bit has been seen
    crc: bool = False  # block: both sides use the CRC
    phase: str = "init"  # block: init | blocks | end | closing
    pending: dict[int, bytes] | None = None  # block: seq -> data
    pending_last: int = 0  # block: seq of the last segment in this sub-block (0: none)
    unused: int = 0
    crc_value: int | None = None
    missing: int = 0
    value: Any = None  # expedited download: the decoded value


class SdoChannel:
    """The SDO server of one node as seen on the bus: requests on 0x600+id, responses on
    0x580+id. One transfer at a time (a new initiate replaces an open one)."""

    def __init__(self, node_id: int, nd: NodeDictionary) -> None:
        self.node_id, self.nd = node_id, nd
        self.t: _Transfer | None = None
        self._prefix = {(s, m): f"SDO {'block ' if m == 'block' else ''}{s} node {node_id}"
                        for s in ("read", "write", "request", "response")
                        for m in ("", "expedited", "segmented", "block")}

    def reset(self) -> None:
        self.t = None

    # ---- helpers ------------------------------------------------------------------------
    def _what(self, service: str, mode: str = "") -> str:
        return self._prefix[(service, mode)]

    def _obj(self, index: int, sub: int) -> dict[str, Any]:
        return {"index": index, "sub": sub, "name": self.nd.name(index, sub)}

    def _done(self, t: _Transfer, raw: bytes, extra: str = "") -> SdoStep:
        self.t = None
        return self._complete(t.service, t.mode, t.index, t.sub, raw, extra, t.crc_value)

    def _complete(self, service: str, mode: str, index: int, sub: int, raw: bytes,
                  extra: str = "", crc: int | None = None) -> SdoStep:
        nd = self.nd
        value = nd.decode(index, sub, raw)
        if mode == "expedited":
            how = ""
        else:
            size = "" if isinstance(value, bytes) else f", {len(raw)} bytes"  # bytes say it
            how = f" ({mode}{size}{extra})"
        f = {"service": service, "mode": mode, "step": "done", "index": index, "sub": sub,
             "name": nd.name(index, sub), "value": jsonable(value)}
        if crc is not None:
            f["crc"] = crc
        return SdoStep(f"{self._prefix[(service, mode)]}: {nd.label(index, sub)} = "
                       f"{nd.show(index, sub, value)}{how}", f, (service, index, sub, raw))

    def _confirmed(self, t: _Transfer) -> SdoStep:
        """An expedited download's confirmation (the request showed the value)."""
        self.t = None
        index, sub = t.index, t.sub
        nd = self.nd
        return SdoStep(f"{self._prefix[('write', 'expedited')]}: {nd.label(index, sub)} "
                       "confirmed",
                       {"service": "write", "mode": "expedited", "step": "done",
                        "index": index, "sub": sub, "name": nd.name(index, sub),
                        "value": jsonable(t.value)}, ("write", index, sub, bytes(t.data)))

    def _step(self, service: str, mode: str, step: str, text: str, **fields: Any) -> SdoStep:
        return SdoStep(f"{self._what(service, mode)}: {text}",
                       {"service": service, "mode": mode, "step": step, **fields})

    def _abort(self, data: bytes, by: str) -> SdoStep:
        _, index, sub = _HEAD.unpack_from(data)
        code = _U32.unpack_from(data, 4)[0]
        self.t = None
        meaning = abort_meaning(code)
        who = "" if by == "server" else " by client"
        return SdoStep(f"SDO abort{who} node {self.node_id}: {self.nd.label(index, sub)}: "
                       f"0x{code:08X} {meaning}",
                       {"service": "abort", "by": by, **self._obj(index, sub),
                        "abort_code": code, "abort_meaning": meaning})

    def _block_segment(self, t: _Transfer, b: int, data: bytes) -> SdoStep:
        seq, last = b & 0x7F, b >> 7
        if t.pending is None:
            t.pending = {}
        t.pending[seq] = data[1:8]
        if last:
            t.pending_last = seq
        return self._step(t.service, "block", "segment",
                          f"segment {seq}" + (", last" if last else ""), seq=seq,
                          last=bool(last))

    def _block_ack(self, t: _Transfer, ackseq: int, blksize: int) -> SdoStep:
        pending = t.pending or {}
        for seq in range(1, ackseq + 1):
            part = pending.get(seq)
            if part is None:
                t.missing += 1
                part = bytes(7)
            t.data += part
        if t.pending_last and t.pending_last <= ackseq:
            t.phase = "end"
        t.pending = None
        t.pending_last = 0
        return self._step(t.service, "block", "ack",
                          f"{ackseq} segments acknowledged, next block size {blksize}",
                          ackseq=ackseq, blksize=blksize)

    def _block_end(self, t: _Transfer, b: int, data: bytes) -> SdoStep:
        t.unused = b >> 2 & 7
        if t.unused:
            del t.data[len(t.data) - t.unused:]
        t.crc_value = struct.unpack_from("<H", data, 1)[0] if t.crc else None
        t.phase = "closing"
        crc = ""
        if t.crc_value is not None:
            ok = binascii.crc_hqx(bytes(t.data), 0) == t.crc_value
            crc = f", CRC 0x{t.crc_value:04X} ({'ok' if ok else 'mismatch'})"
        return self._step(t.service, "block", "end",
                          f"end, {t.unused} bytes unused in the last segment{crc}",
                          unused=t.unused, crc=t.crc_value)

    def _block_close(self, t: _Transfer) -> SdoStep:
        notes = ""
        if t.crc_value is not None:
            ok = binascii.crc_hqx(bytes(t.data), 0) == t.crc_value
            notes += ", CRC ok" if ok else ", CRC mismatch"
        if t.size is not None and t.size != len(t.data):
            notes += f", {t.size} announced"
        if t.missing:
            notes += f", {t.missing} segments missing from the log"
        return self._done(t, bytes(t.data), notes)

    # ---- client -> server ----------------------------------------------------------------
    def _frame_head(self, data: bytes, kind: str, blocks_of: str,
                    side: str) -> SdoStep | None:
        """What both directions read first: a frame that is no SDO frame, a sub-block's
        segment of a block transfer (``blocks_of``: the service whose data this side sends),
        an abort by ``side``; None for anything else."""
        if len(data) != 8:
            return self._step(kind, "", "invalid",
                              f"{len(data)} data bytes (an SDO frame has 8): ignored")
        t = self.t
        if t is not None and t.mode == "block" and t.service == blocks_of \
                and t.phase == "blocks" and data[0] != 0x80:
            return self._block_segment(t, data[0], data)
        if data[0] >> 5 == 4:
            return self._abort(data, side)
        return None

    def _segmented_initiate(self, service: str, data: bytes, index: int,
                            sub: int) -> SdoStep:
        size = _U32.unpack_from(data, 4)[0] if data[0] & 1 else None
        self.t = _Transfer(service, "segmented", index, sub, size)
        return self._step(service, "segmented", "initiate",
                          f"{self.nd.label(index, sub)}, segmented"
                          + (f", {size} bytes" if size is not None else ""),
                          **self._obj(index, sub), size=size)

    def request(self, data: bytes) -> SdoStep:
        head = self._frame_head(data, "request", "write", "client")
        if head is not None:
            return head
        b = data[0]
        t = self.t
        ccs = b >> 5
        if ccs == 1:
            _, index, sub = _HEAD.unpack_from(data)
            if b & 2:  # expedited
                n = 4 - (b >> 2 & 3) if b & 1 else 4
                raw = data[4:4 + n]
                nd = self.nd
                value = nd.decode(index, sub, raw)
                self.t = _Transfer("write", "expedited", index, sub, n, raw, value=value)
                return SdoStep(f"{self._prefix[('write', 'expedited')]}: "
                               f"{nd.label(index, sub)} = {nd.show(index, sub, value)}",
                               {"service": "write", "mode": "expedited", "step": "request",
                                "index": index, "sub": sub, "name": nd.name(index, sub),
                                "value": jsonable(value)})
            return self._segmented_initiate("write", data, index, sub)
        if ccs == 0:
            if t is None or t.service != "write" or t.mode != "segmented":
                return self._step("write", "segmented", "segment",
                                  "download segment outside a transfer")
            n = b >> 1 & 7
            toggle = b >> 4 & 1
            t.data += data[1:8 - n]
            t.last = bool(b & 1)
            note = "" if toggle == t.toggle else " (toggle bit not alternated)"
            return self._step("write", "segmented", "segment",
                              f"segment, {7 - n} bytes" + (", last" if t.last else "") + note,
                              toggle=toggle, last=t.last)
        if ccs == 2:
            _, index, sub = _HEAD.unpack_from(data)
            self.t = _Transfer("read", "expedited", index, sub)
            return self._step("read", "", "request", self.nd.label(index, sub),
                              **self._obj(index, sub))
        if ccs == 3:
            return self._step("read", "segmented", "segment request",
                              f"segment request (toggle {b >> 4 & 1})", toggle=b >> 4 & 1)
        if ccs == 6:
            return self._block_download_request(b, data)
        if ccs == 5:
            return self._block_upload_request(b, data)
        return self._step("request", "", "invalid",
                          f"unknown client command specifier {ccs} (0x{b:02X})")

    def _block_download_request(self, b: int, data: bytes) -> SdoStep:
        t = self.t
        if b & 1 == 0:  # initiate
            _, index, sub = _HEAD.unpack_from(data)
            size = _U32.unpack_from(data, 4)[0] if b & 2 else None
            self.t = _Transfer("write", "block", index, sub, size, crc=bool(b & 4))
            return self._step("write", "block", "initiate",
                              f"{self.nd.label(index, sub)}"
                              + (f", {size} bytes" if size is not None else "")
                              + (", CRC" if b & 4 else ""), **self._obj(index, sub), size=size)
        if t is None or t.mode != "block" or t.service != "write":
            return self._step("write", "block", "end", "block download end outside a transfer")
        return self._block_end(t, b, data)

    def _block_upload_request(self, b: int, data: bytes) -> SdoStep:
        t = self.t
        cs = b & 3
        if cs == 0:
            _, index, sub = _HEAD.unpack_from(data)
            self.t = _Transfer("read", "block", index, sub, crc=bool(b & 4))
            return self._step("read", "block", "initiate",
                              f"{self.nd.label(index, sub)}, block size {data[4]}"
                              + (", CRC" if b & 4 else ""), **self._obj(index, sub),
                              blksize=data[4])
        if t is None or t.mode != "block" or t.service != "read":
            return self._step("read", "block", "invalid", "block upload outside a transfer")
        if cs == 3:
            t.phase = "blocks"
            return self._step("read", "block", "start", "start")
        if cs == 2:
            return self._block_ack(t, data[1], data[2])
        return self._block_close(t)  # cs 1: the client's end response

    # ---- server -> client ----------------------------------------------------------------
    def response(self, data: bytes) -> SdoStep:
        head = self._frame_head(data, "response", "read", "server")
        if head is not None:
            return head
        b = data[0]
        t = self.t
        scs = b >> 5
        if scs == 3:
            _, index, sub = _HEAD.unpack_from(data)
            if t is not None and t.service == "write" and t.index == index and t.sub == sub:
                if t.mode == "expedited":
                    return self._confirmed(t)
                return self._step("write", t.mode, "initiate confirmed",
                                  f"{self.nd.label(index, sub)}, initiate confirmed",
                                  **self._obj(index, sub))
            return self._step("write", "", "confirmed",
                              f"{self.nd.label(index, sub)} confirmed",
                              **self._obj(index, sub))
        if scs == 1:
            if t is None or t.service != "write" or t.mode != "segmented":
                return self._step("write", "segmented", "segment confirmed",
                                  "segment confirmed outside a transfer")
            t.toggle ^= 1
            if t.last:
                return self._done(t, bytes(t.data))
            return self._step("write", "segmented", "segment confirmed", "segment confirmed")
        if scs == 2:
            _, index, sub = _HEAD.unpack_from(data)
            if b & 2:  # expedited
                n = 4 - (b >> 2 & 3) if b & 1 else 4
                self.t = None
                return self._complete("read", "expedited", index, sub, data[4:4 + n])
            return self._segmented_initiate("read", data, index, sub)
        if scs == 0:
            if t is None or t.service != "read" or t.mode != "segmented":
                return self._step("read", "segmented", "segment",
                                  "upload segment outside a transfer")
            n = b >> 1 & 7
            toggle = b >> 4 & 1
            note = "" if toggle == t.toggle else " (toggle bit not alternated)"
            t.toggle ^= 1
            t.data += data[1:8 - n]
            if b & 1:
                return self._done(t, bytes(t.data), note)
            return self._step("read", "segmented", "segment",
                              f"segment, {7 - n} bytes{note}", toggle=toggle)
        if scs == 5:
            return self._block_download_response(b, data)
        if scs == 6:
            return self._block_upload_response(b, data)
        return self._step("response", "", "invalid",
                          f"unknown server command specifier {scs} (0x{b:02X})")

    def _block_download_response(self, b: int, data: bytes) -> SdoStep:
        t = self.t
        if t is None or t.mode != "block" or t.service != "write":
            return self._step("write", "block", "invalid",
                              "block download response outside a transfer")
        ss = b & 3
        if ss == 0:
            t.crc = t.crc and bool(b & 4)
            t.phase = "blocks"
            return self._step("write", "block", "initiate confirmed",
                              f"{self.nd.label(t.index, t.sub)}, block size {data[4]}"
                              + (", CRC" if t.crc else ""), blksize=data[4])
        if ss == 2:
            step = self._block_ack(t, data[1], data[2])
            if t.phase != "end":
                t.phase = "blocks"
            return step
        return self._block_close(t)  # ss 1: end response

    def _block_upload_response(self, b: int, data: bytes) -> SdoStep:
        t = self.t
        if b & 1 == 0:  # initiate response
            _, index, sub = _HEAD.unpack_from(data)
            crc = bool(b & 4) and t is not None and t.crc
            size = _U32.unpack_from(data, 4)[0] if b & 2 else None
            self.t = _Transfer("read", "block", index, sub, size, crc=crc)
            return self._step("read", "block", "initiate confirmed",
                              f"{self.nd.label(index, sub)}"
                              + (f", {size} bytes" if size is not None else "")
                              + (", CRC" if crc else ""), **self._obj(index, sub), size=size)
        if t is None or t.mode != "block" or t.service != "read":
            return self._step("read", "block", "invalid", "block upload end outside a transfer")
        return self._block_end(t, b, data)

