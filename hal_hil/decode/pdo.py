"""One node's PDOs as the log configures them (CiA 301 7.5.2.35-38): communication parameter
sub 1 (COB-ID, bit 31 = PDO not valid) and mapping (sub 0 = count, subs 1..64 =
``index << 16 | sub << 8 | bits``), starting from the EDS defaults and changed by every SDO
download the node confirmed (or upload it answered). A PDO's frame is decoded through its
present mapping, compiled to one :class:`struct.Struct` when every entry is byte-aligned.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any

from canopen.objectdictionary import datatypes

from hal_hil.decode.tables import COB_INVALID, PDO_RANGE, RPDO_COMM, RPDO_MAP, TPDO_COMM, TPDO_MAP
from hal_hil.decode.values import STRUCT_CODES, Formatter, Memo, NodeDictionary, jsonable

_UNSIGNED_CODES = {8: "B", 16: "H", 32: "I", 64: "Q"}
SIGNED = frozenset(datatypes.SIGNED_TYPES)
INT_TYPES = frozenset(datatypes.INTEGER_TYPES) | {datatypes.BOOLEAN}
_CODE: dict[str, Any] = {}  # generated source -> code object (it depends on the shape only)


@dataclass
class Entry:
    index: int
    sub: int
    bits: int
    key: str  # "0x6041:00"
    prefix: str  # "0x6041 Statusword = "
    fmt: Formatter
    int_typed: bool  # goes to JSON as it is (floats and bytes go through jsonable)


class Compiled:
    """A mapping ready to decode frames: ``render(data)`` -> (values, text, fields).

    ``render`` is generated per mapping (as dataclasses and namedtuple generate their
    methods): one struct unpack and one f-string, so that a PDO costs about as much as
    python-can's parsing of its line. The text starts with ``head`` (``TPDO1 node 1: ``).
    """

    def __init__(self, nd: NodeDictionary, words: list[int], head: str = "") -> None:
        self.entries: list[Entry] = []
        codes, bits_total, aligned = "<", 0, True
        self._layout: list[tuple[int, int, int | None, Entry | None]] = []
        for word in words:
            if word == 0:  # an empty entry (a node refuses it in use: 0x06040041)
                continue
            index, sub, bits = word >> 16, word >> 8 & 0xFF, word & 0xFF
            dummy = 0 < index < 0x20
            var = None if dummy else nd.variable(index, sub)
            dtype = var.data_type if var is not None else None
            code = STRUCT_CODES.get(dtype) if dtype is not None else _UNSIGNED_CODES.get(bits)
            if code is not None and struct.calcsize(code) * 8 != bits:
                code = None
            if dummy:
                code = f"{bits // 8}x" if bits % 8 == 0 else None
            aligned = aligned and code is not None
            entry = None
            if not dummy:
                entry = Entry(index, sub, bits, f"0x{index:04X}:{sub:02X}",
                              nd.label(index, sub, short=True) + " = ", nd.formatter(index, sub),
                              var is None or dtype in INT_TYPES)
                self.entries.append(entry)
            self._layout.append((bits_total, bits, dtype, entry))
            codes += code or ""
            bits_total += bits
        self.bits = bits_total
        self.size = (bits_total + 7) // 8
        self.struct = struct.Struct(codes) if aligned else None
        self.statusword = next((i for i, e in enumerate(self.entries)
                                if (e.index, e.sub) == (0x6041, 0)), None)
        self.render = self._generate(head)

    def _generate(self, head: str) -> Any:
        env: dict[str, Any] = {"_unpack": self.struct.unpack_from if self.struct is not None
                               else self.values, "_j": jsonable, "_head": head}
        text, fields = ["{_head}"], []
        for i, e in enumerate(self.entries):
            env[f"_p{i}"], env[f"_k{i}"] = (", " if i else "") + e.prefix, e.key
            if e.fmt is str:
                text.append(f"{{_p{i}}}{{v{i}}}")
            elif isinstance(e.fmt, Memo):  # a dict look-up, the formatter only on a miss
                env[f"_f{i}"], env[f"_c{i}"] = e.fmt, e.fmt.cache.get
                text.append(f"{{_p{i}}}{{_c{i}(v{i}) or _f{i}(v{i})}}")
            else:
                env[f"_f{i}"] = e.fmt
                text.append(f"{{_p{i}}}{{_f{i}(v{i})}}")
            fields.append(f"_k{i}: v{i}" if e.int_typed else f"_k{i}: _j(v{i})")
        if not self.entries:
            text.append("nothing mapped")
        names = "".join(f"v{i}, " for i in range(len(self.entries)))
        args = ", ".join(f"{k}={k}" for k in env)
        src = (f"def render(data, {args}):\n"
               f"    values = _unpack(data)\n"
               + (f"    {names}= values\n" if names else "")
               + f"    return values, f\"{''.join(text)}\", {{{', '.join(fields)}}}\n")
        code = _CODE.get(src)
        if code is None:
            code = _CODE[src] = compile(src, "<hal_hil.decode PDO>", "exec")
        exec(code, env)  # names and formatters are bound as defaults, never in the source
        return env["render"]

    def values(self, data: bytes) -> tuple[Any, ...]:
        """The mapped values, for mappings that are not byte-aligned (bit fields, 24-bit)."""
        whole = int.from_bytes(data[:self.size], "little")
        out = []
        for offset, bits, dtype, entry in self._layout:
            if entry is None:
                continue
            raw = whole >> offset & ((1 << bits) - 1)
            if dtype in SIGNED and raw >> (bits - 1):
                raw -= 1 << bits
            elif dtype == datatypes.BOOLEAN:
                raw = bool(raw)
            elif dtype in (datatypes.REAL32, datatypes.REAL64) and bits in (32, 64):
                raw = struct.unpack("<f" if bits == 32 else "<d",
                                    raw.to_bytes(bits // 8, "little"))[0]
            out.append(raw)
        return tuple(out)


@dataclass
class Pdo:
    """One PDO of one node."""

    name: str  # RPDO1 ... TPDO512
    transmit: bool
    comm: int
    mapping: int
    cob_id: int | None
    count: int = 0
    words: dict[int, int] = field(default_factory=dict)  # mapping sub -> entry
    valid: bool = False  # COB-ID known and bit 31 clear
    can_id: int | None = None  # COB-ID bits 0-10
    _compiled: Compiled | None = None

    def __post_init__(self) -> None:
        self.set_cob_id(self.cob_id)

    def set_cob_id(self, cob_id: int | None) -> None:
        self.cob_id = cob_id
        self.valid = cob_id is not None and not cob_id & COB_INVALID
        self.can_id = None if cob_id is None else cob_id & 0x7FF

    def copy(self) -> Pdo:
        return Pdo(self.name, self.transmit, self.comm, self.mapping, self.cob_id, self.count,
                   dict(self.words), _compiled=self._compiled)

    def compiled(self, nd: NodeDictionary,
                 cache: dict[tuple[str, tuple[int, ...]], Compiled] | None = None) -> Compiled:
        """The present mapping compiled (from ``cache`` when this mapping was seen before)."""
        if self._compiled is None:
            words = tuple(self.words.get(s, 0) for s in range(1, self.count + 1))
            c = cache.get((self.name, words)) if cache is not None else None
            if c is None:
                c = Compiled(nd, list(words), f"{self.name} node {nd.node_id}: ")
                if cache is not None:
                    cache[(self.name, words)] = c
            self._compiled = c
        return self._compiled


class NodePdos:
    """Every PDO the node's EDS has (or the log configures), by communication index."""

    def __init__(self, nd: NodeDictionary) -> None:
        self.nd = nd
        self.pdos: dict[int, Pdo] = {}
        self.compiled: dict[tuple[str, tuple[int, ...]], Compiled] = {}  # (name, mapping)
        self._defaults = {comm: self._default(comm) for comm in self._present()}
        self._touched: set[int] = set(self._defaults)  # written since the last reset
        self.reset()

    def _present(self) -> list[int]:
        od = self.nd.od
        return [c for base, mbase in ((RPDO_COMM, RPDO_MAP), (TPDO_COMM, TPDO_MAP))
                for c in range(base, base + PDO_RANGE)
                if c in od.indices or c - base + mbase in od.indices]

    def can_ids(self) -> set[int]:
        return {p.can_id for p in self.pdos.values() if p.can_id is not None}

    def reset(self) -> set[int]:
        """Back to the EDS defaults (power-on, reset node, reset communication); the COB-IDs
        before and after, for the decoder's dispatch."""
        ids: set[int] = set()
        for comm in self._touched:
            old = self.pdos.pop(comm, None)
            if old is not None and old.can_id is not None:
                ids.add(old.can_id)
            default = self._defaults.get(comm)
            if default is not None:
                self.pdos[comm] = default.copy()
                if default.can_id is not None:
                    ids.add(default.can_id)
        self._touched = set()
        return ids

    def _default(self, comm: int) -> Pdo:
        transmit = comm >= TPDO_COMM
        n = comm - (TPDO_COMM if transmit else RPDO_COMM)
        mapping = (TPDO_MAP if transmit else RPDO_MAP) + n
        nd = self.nd
        count = nd.default(mapping, 0) or 0
        words = {s: nd.default(mapping, s) or 0 for s in range(1, 65)
                 if nd.variable(mapping, s) is not None}
        return Pdo(f"{'TPDO' if transmit else 'RPDO'}{n + 1}", transmit, comm, mapping,
                   nd.default(comm, 1), count, words)

    def _get(self, comm: int) -> Pdo:
        self._touched.add(comm)
        pdo = self.pdos.get(comm)
        if pdo is None:
            pdo = self.pdos[comm] = self._default(comm)
        return pdo

    def write(self, index: int, sub: int, raw: bytes) -> set[int]:
        """A value the node took (or reported) for a PDO parameter (``index`` in 0x1400-0x1BFF);
        the COB-IDs whose PDO changed (for the decoder's dispatch), empty if none did."""
        value = int.from_bytes(raw[:4], "little")
        if RPDO_COMM <= index < RPDO_COMM + PDO_RANGE or TPDO_COMM <= index < TPDO_COMM \
                + PDO_RANGE:
            if sub != 1:
                return set()
            pdo = self._get(index)
            if pdo.cob_id == value:
                return set()
            old = pdo.can_id
            pdo.set_cob_id(value)
            return {i for i in (old, pdo.can_id) if i is not None}
        pdo = self._get(index - (RPDO_MAP - RPDO_COMM))  # == TPDO_MAP - TPDO_COMM
        if sub == 0:
            pdo.count = value & 0xFF
        else:
            pdo.words[sub] = value
        pdo._compiled = None
        return set()
