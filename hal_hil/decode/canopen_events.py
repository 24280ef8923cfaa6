"""CAN frames to CANopen events: NMT, SYNC, heartbeat, EMCY, SDO, PDO and CiA 402 state.

:class:`Decoder` keeps per-node state (object dictionary, PDO configuration, open SDO transfer,
last statusword) and turns each :class:`can.Message` into one event, plus a ``state`` event
when a statusword shows a new CiA 402 state. Frames are told apart by COB-ID as CiA 301's
predefined connection set has them (NMT 0x000, SYNC 0x080, EMCY 0x080+id, TIME 0x100, SDO
0x580/0x600+id, heartbeat 0x700+id, LSS 0x7E4/0x7E5), except that a COB-ID some node's PDO uses
(as its EDS or the log's SDO traffic configured it) is that PDO. Every node gets its EDS from
``eds`` (node id -> file), else ``default_eds``, else this project's ``servo_drive.eds``; a node
is set up the first time a frame names it.
"""

from __future__ import annotations

import datetime
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can

from hal_hil.cia402 import State, state_of
from hal_hil.decode.eds import DEFAULT_EDS, load_dictionary
from hal_hil.decode.pdo import NodePdos, Pdo
from hal_hil.decode.sdo import SdoChannel
from hal_hil.decode.tables import (
    NMT_COMMANDS,
    NMT_STATES,
    emcy_meaning,
    error_register_bits,
)
from hal_hil.decode.values import NodeDictionary, is_pdo_comm, is_pdo_map, show_bytes

KINDS = ("nmt", "sync", "heartbeat", "emcy", "sdo", "pdo", "state", "other", "bad")
EPOCH_1984 = datetime.datetime(1984, 1, 1, tzinfo=datetime.UTC)


@dataclass(slots=True)
class Event:
    """One decoded fact. ``line``: the log line (or the frame's position, from 1);
    ``timestamp``: the frame's (None for a bad line); ``node``: the node it is about (0: an
    NMT command to all nodes; None: no node, e.g. SYNC); ``kind``: one of :data:`KINDS`."""

    line: int
    timestamp: float | None
    can_id: int | None
    node: int | None
    kind: str
    text: str
    fields: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """What ``--json`` prints, one object per event."""
        return {"line": self.line, "timestamp": self.timestamp, "can_id": self.can_id,
                "node": self.node, "kind": self.kind, "text": self.text,
                "fields": self.fields}


class Node:
    """What the decoder knows of one node."""

    def __init__(self, node_id: int, nd: NodeDictionary) -> None:
        self.id, self.nd = node_id, nd
        self.sdo = SdoChannel(node_id, nd)
        self.pdos = NodePdos(nd)
        self.statusword: int | None = None
        self.state: State | None = None
        self.nmt_state: int | None = None

    def reset_communication(self) -> set[int]:
        """Boot-up: PDO parameters back to the EDS defaults, no SDO transfer open; the PDO
        COB-IDs that may have changed."""
        self.sdo.reset()
        return self.pdos.reset()


Handler = Callable[[can.Message, int, int], list[Event]]


class Decoder:
    """Per-node state and the frame dispatch; :meth:`decode` one message at a time."""

    def __init__(self, eds: Mapping[int, str | Path] | None = None,
                 default_eds: str | Path | None = None) -> None:
        self.eds = {int(n): Path(f) for n, f in (eds or {}).items()}
        self.default_eds = Path(default_eds) if default_eds is not None else DEFAULT_EDS
        for f in {*self.eds.values(), self.default_eds}:
            load_dictionary(f)  # EdsError now rather than at the first frame
        self.nodes: dict[int, Node] = {}
        self._pdo_ids: dict[int, tuple[Node, Pdo]] = {}
        self._dirty: set[int] = set()  # COB-IDs whose PDO may have changed
        fc: list[Handler] = [self._other] * 16
        fc[0], fc[1], fc[2] = self._nmt, self._sync_or_emcy, self._time
        for f in range(3, 11):
            fc[f] = self._unknown_pdo
        fc[11], fc[12], fc[14], fc[15] = self._sdo_response, self._sdo_request, \
            self._heartbeat, self._lss
        self._by_function = fc
        for n in sorted(self.eds):
            self.node(n)

    # ---- nodes -------------------------------------------------------------------------
    def node(self, node_id: int) -> Node:
        """The node's state, set up (EDS defaults) on first use."""
        node = self.nodes.get(node_id)
        if node is None:
            path = self.eds.get(node_id, self.default_eds)
            nd = NodeDictionary(node_id, load_dictionary(path), str(path))
            node = self.nodes[node_id] = Node(node_id, nd)
            self._dirty |= node.pdos.can_ids()
        return node

    def _refresh(self) -> None:
        """Which PDO each changed COB-ID now is: a valid PDO wins over one that is not, then
        the lower node id."""
        ids = self._dirty
        best: dict[int, tuple[bool, int, Node, Pdo]] = {}
        for node in self.nodes.values():
            for pdo in node.pdos.pdos.values():
                cid = pdo.can_id
                if cid in ids and cid:
                    rank = (pdo.valid, -node.id)
                    have = best.get(cid)
                    if have is None or rank > have[:2]:
                        best[cid] = (*rank, node, pdo)
        for cid in ids:
            hit = best.get(cid)
            if hit is None:
                self._pdo_ids.pop(cid, None)
            else:
                self._pdo_ids[cid] = (hit[2], hit[3])
        self._dirty = set()

    # ---- dispatch ------------------------------------------------------------------------
    def decode(self, msg: can.Message, line: int = 0) -> list[Event]:
        """The events of one frame (usually one; a statusword with a new state adds one)."""
        if self._dirty:
            self._refresh()
        if msg.is_extended_id or msg.is_remote_frame:  # error frames are extended too
            return self._special(msg, line)
        cid = msg.arbitration_id
        hit = self._pdo_ids.get(cid)
        if hit is None:
            return self._by_function[cid >> 7](msg, line, cid)
        node, pdo = hit
        c = pdo._compiled
        data = msg.data
        if c is None or len(data) != c.size or not pdo.valid:
            return self._pdo(msg, line, node, pdo)
        # the common case, kept here (a PDO is most of any log): see _pdo
        values, text, fields = c.render(data)
        return self._pdo_events(msg, line, node, pdo, c, values, text, fields)

    def _event(self, msg: can.Message, line: int, node: int | None, kind: str, text: str,
               **fields: Any) -> list[Event]:
        return [Event(line, msg.timestamp, msg.arbitration_id, node, kind, text, fields)]

    def _special(self, msg: can.Message, line: int) -> list[Event]:
        cid = msg.arbitration_id
        if msg.is_error_frame:
            return self._event(msg, line, None, "other", "error frame "
                               + show_bytes(bytes(msg.data)), error_frame=True)
        if msg.is_extended_id:
            return self._event(msg, line, None, "other", f"29-bit frame 0x{cid:08X}: "
                               + show_bytes(bytes(msg.data)), extended=True)
        if 3 <= cid >> 7 <= 10 and cid & 0x7F and cid & 0x7F not in self.nodes:
            self.node(cid & 0x7F)  # its EDS default PDOs may include this COB-ID
            self._refresh()
        hit = self._pdo_ids.get(cid)
        if hit is not None:
            return self._event(msg, line, hit[0].id, "pdo",
                               f"{hit[1].name} node {hit[0].id}: remote request",
                               pdo=hit[1].name, remote=True)
        if cid >> 7 == 14 and cid & 0x7F:
            return self._event(msg, line, cid & 0x7F, "heartbeat",
                               f"node guarding request node {cid & 0x7F}", remote=True)
        return self._event(msg, line, None, "other", f"remote request 0x{cid:03X}",
                           remote=True)

    def _other(self, msg: can.Message, line: int, cid: int) -> list[Event]:
        return self._event(msg, line, None, "other",
                           f"frame 0x{cid:03X}: {show_bytes(bytes(msg.data))}")

    # ---- NMT, SYNC, EMCY, TIME, LSS, heartbeat -------------------------------------------
    def _nmt(self, msg: can.Message, line: int, cid: int) -> list[Event]:
        d = msg.data
        if cid != 0:
            return self._other(msg, line, cid)
        if len(d) != 2:
            return self._event(msg, line, None, "nmt",
                               f"NMT command with {len(d)} data bytes (2 expected): ignored")
        cs, target = d[0], d[1]
        name = NMT_COMMANDS.get(cs, f"unknown command 0x{cs:02X}")
        who = "all nodes" if target == 0 else f"node {target}"
        return self._event(msg, line, target, "nmt", f"NMT {name}: {who}", command=cs,
                           command_name=name, target=target)

    def _sync_or_emcy(self, msg: can.Message, line: int, cid: int) -> list[Event]:
        d = msg.data
        if cid == 0x080:
            n = len(d)
            if n == 0:
                return [Event(line, msg.timestamp, cid, None, "sync", "SYNC", {})]
            if n == 1:
                return [Event(line, msg.timestamp, cid, None, "sync", f"SYNC counter {d[0]}",
                              {"counter": d[0]})]
            return self._event(msg, line, None, "sync",
                               f"SYNC with {n} data bytes (0 or 1 expected)", length=n)
        node = self.node(cid - 0x80)
        if len(d) < 3:
            return self._event(msg, line, node.id, "emcy",
                               f"EMCY node {node.id}: {len(d)} data bytes (8 expected)")
        code, reg = d[0] | d[1] << 8, d[2]
        extra = bytes(d[3:8])
        bits = error_register_bits(reg)
        regtext = f"error register 0x{reg:02X}" + (f" ({', '.join(bits)})" if bits else "")
        what = "error reset (no error)" if code == 0 else f"0x{code:04X} {emcy_meaning(code)}"
        text = f"EMCY node {node.id}: {what}, {regtext}"
        if any(extra):
            text += f", manufacturer data {extra.hex(' ').upper()}"
        return self._event(msg, line, node.id, "emcy", text, code=code,
                           meaning=emcy_meaning(code), register=reg, register_bits=bits,
                           manufacturer=extra.hex())

    def _time(self, msg: can.Message, line: int, cid: int) -> list[Event]:
        d = msg.data
        if cid != 0x100 or len(d) != 6:
            return self._other(msg, line, cid)
        ms = int.from_bytes(d[0:4], "little") & 0x0FFFFFFF
        days = d[4] | d[5] << 8
        when = EPOCH_1984 + datetime.timedelta(days=days, milliseconds=ms)
        return self._event(msg, line, None, "other",
                           f"TIME {when.isoformat(timespec='milliseconds')}", days=days, ms=ms)

    def _lss(self, msg: can.Message, line: int, cid: int) -> list[Event]:
        if cid not in (0x7E4, 0x7E5) or not msg.data:
            return self._other(msg, line, cid)
        who = "master request" if cid == 0x7E5 else "slave response"
        return self._event(msg, line, None, "other",
                           f"LSS {who}: command 0x{msg.data[0]:02X} "
                           f"{show_bytes(bytes(msg.data))}", lss=msg.data[0])

    def _heartbeat(self, msg: can.Message, line: int, cid: int) -> list[Event]:
        n = cid & 0x7F
        d = msg.data
        if n == 0 or cid >= 0x780:
            return self._other(msg, line, cid)
        node = self.node(n)
        if len(d) != 1:
            return self._event(msg, line, n, "heartbeat",
                               f"heartbeat node {n}: {len(d)} data bytes (1 expected)")
        state = d[0] & 0x7F
        name = NMT_STATES.get(state, f"unknown state 0x{state:02X}")
        node.nmt_state = state
        toggle = " (toggle bit set)" if d[0] & 0x80 else ""
        if state == 0:
            self._dirty |= node.reset_communication()
            return self._event(msg, line, n, "heartbeat", f"boot-up node {n}", state=0,
                               state_name=name)
        return self._event(msg, line, n, "heartbeat", f"heartbeat node {n}: {name}{toggle}",
                           state=state, state_name=name)

    # ---- SDO -----------------------------------------------------------------------------
    def _sdo_request(self, msg: can.Message, line: int, cid: int) -> list[Event]:
        if not cid & 0x7F:
            return self._other(msg, line, cid)
        node = self.node(cid & 0x7F)
        return self._sdo(msg, line, node, node.sdo.request(bytes(msg.data)))

    def _sdo_response(self, msg: can.Message, line: int, cid: int) -> list[Event]:
        if not cid & 0x7F:
            return self._other(msg, line, cid)
        node = self.node(cid & 0x7F)
        return self._sdo(msg, line, node, node.sdo.response(bytes(msg.data)))

    def _sdo(self, msg: can.Message, line: int, node: Node, step: Any) -> list[Event]:
        events = [Event(line, msg.timestamp, msg.arbitration_id, node.id, "sdo", step.text,
                        step.fields)]
        if step.done is not None:
            _, index, sub, raw = step.done
            if is_pdo_comm(index) or is_pdo_map(index):
                self._dirty |= node.pdos.write(index, sub, raw)
            elif index == 0x6041 and sub == 0 and len(raw) >= 2:
                ev = self._statusword(node, raw[0] | raw[1] << 8, msg, line)
                if ev is not None:
                    events.append(ev)
        return events

    # ---- PDO and CiA 402 state -------------------------------------------------------------
    def _unknown_pdo(self, msg: can.Message, line: int, cid: int) -> list[Event]:
        n = cid & 0x7F
        if n and n not in self.nodes:
            self.node(n)  # its EDS default PDOs may include this COB-ID
            self._refresh()
            hit = self._pdo_ids.get(cid)
            if hit is not None:
                return self._pdo(msg, line, hit[0], hit[1])
        return self._event(msg, line, n or None, "pdo",
                           f"PDO 0x{cid:03X} (no node's PDO has this COB-ID): "
                           + show_bytes(bytes(msg.data)), pdo=None)

    def _pdo(self, msg: can.Message, line: int, node: Node, pdo: Pdo) -> list[Event]:
        data = msg.data
        c = pdo._compiled or pdo.compiled(node.nd, node.pdos.compiled)
        n = len(data)
        if n < c.size:
            return self._event(msg, line, node.id, "pdo",
                               f"{pdo.name} node {node.id}: {n} bytes, the mapping needs "
                               f"{c.size}: {show_bytes(bytes(data))}", pdo=pdo.name,
                               short=True)
        values, text, fields = c.render(data)
        if n > c.size:
            text += f" (+{n - c.size} bytes not mapped)"
        if not pdo.valid:
            text += " [PDO not valid]"
        return self._pdo_events(msg, line, node, pdo, c, values, text, fields)

    def _pdo_events(self, msg: can.Message, line: int, node: Node, pdo: Pdo, c: Any,
                    values: Any, text: str, fields: Any) -> list[Event]:
        """The PDO's event, and a CiA 402 state change when it carries a new statusword."""
        ev = Event(line, msg.timestamp, msg.arbitration_id, node.id, "pdo", text,
                   {"pdo": pdo.name, "values": fields})
        sw = c.statusword
        if sw is not None and values[sw] != node.statusword:
            state = self._statusword(node, values[sw], msg, line)
            if state is not None:
                return [ev, state]
        return [ev]

    def _statusword(self, node: Node, sw: int, msg: can.Message, line: int) -> Event | None:
        node.statusword = sw
        state = state_of(sw)
        if state is node.state:
            return None
        old, node.state = node.state, state
        text = (f"node {node.id}: CiA 402 {old.value} -> {state.value}" if old is not None
                else f"node {node.id}: CiA 402 state {state.value}")
        return Event(line, msg.timestamp, msg.arbitration_id, node.id, "state", text,
                     {"from": old.value if old is not None else None, "to": state.value,
                      "statusword": sw})


def decode_frames(messages: Iterable[can.Message], decoder: Decoder | None = None,
                  **kw: Any) -> Iterator[Event]:
    """Events of messages (``line`` = the message's position, from 1). ``kw``: Decoder's."""
    dec = decoder or Decoder(**kw)
    for line, msg in enumerate(messages, 1):
        yield from dec.decode(msg, line)
