"""One node's object dictionary as the decoder reads it: names, data types, EDS defaults, and
how a value prints (hex for bit fields and COB-IDs, CiA 402 states, modes, error codes).

The dictionary is canopen's (:func:`canopen.import_od`), parsed once per EDS file with node id
0, so a ``$NODEID`` default is the offset; :meth:`NodeDictionary.default` adds the node id.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import canopen
from canopen.objectdictionary import ODArray, ODRecord, ODVariable, datatypes

from hal_hil.cia402 import mode_name, state_of
from hal_hil.decode.tables import (
    HEX_OBJECTS,
    PDO_RANGE,
    RPDO_COMM,
    RPDO_MAP,
    TPDO_COMM,
    TPDO_MAP,
    controlword_command,
    emcy_meaning,
)

Value = int | float | str | bytes
Formatter = Callable[[Any], str]

# CiA 301 data type -> struct code, for the types a PDO carries (byte-aligned, fixed size)
STRUCT_CODES = {datatypes.BOOLEAN: "?", datatypes.INTEGER8: "b", datatypes.INTEGER16: "h",
                datatypes.INTEGER32: "i", datatypes.INTEGER64: "q", datatypes.UNSIGNED8: "B",
                datatypes.UNSIGNED16: "H", datatypes.UNSIGNED32: "I",
                datatypes.UNSIGNED64: "Q", datatypes.REAL32: "f", datatypes.REAL64: "d"}
UNSIGNED = frozenset(datatypes.UNSIGNED_TYPES)
SHOWN_BYTES = 16  # a DOMAIN or OCTET_STRING prints its first 16 bytes


def is_pdo_comm(index: int) -> bool:
    return RPDO_COMM <= index < RPDO_COMM + PDO_RANGE or TPDO_COMM <= index < TPDO_COMM \
        + PDO_RANGE


def is_pdo_map(index: int) -> bool:
    return RPDO_MAP <= index < RPDO_MAP + PDO_RANGE or TPDO_MAP <= index < TPDO_MAP + PDO_RANGE


def is_hex(index: int, sub: int) -> bool:
    if index in HEX_OBJECTS:
        return True
    return (is_pdo_comm(index) and sub == 1) or (is_pdo_map(index) and sub >= 1)


def show_bytes(data: bytes) -> str:
    head = data[:SHOWN_BYTES].hex(" ").upper()
    more = " ..." if len(data) > SHOWN_BYTES else ""
    return f"{len(data)} bytes [{head}{more}]" if data else "0 bytes"


def jsonable(value: Value | None) -> Any:
    """JSON for a decoded value: bytes as hex, non-finite floats as text."""
    if isinstance(value, bytes | bytearray):
        return bytes(value).hex()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def _plain(value: Any) -> str:
    if isinstance(value, bytes | bytearray):
        return show_bytes(bytes(value))
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float):
        return f"{value:.7g}"
    return str(value)


class Memo:
    """A formatter of an object whose values repeat (statusword, mode, error code): each text
    is made once; ``cache`` is the dict, which generated PDO code reads directly."""

    __slots__ = ("cache", "fn")

    def __init__(self, fn: Formatter) -> None:
        self.fn, self.cache = fn, {}

    def __call__(self, value: Any) -> str:
        text = self.cache.get(value)
        if text is None:
            text = self.fn(value)
            if len(self.cache) < 70_000:
                self.cache[value] = text
        return text


statusword_text = Memo(lambda sw: f"0x{sw:04X} ({state_of(sw).value})")


class NodeDictionary:
    """canopen's object dictionary of one node, with per-object formatters cached."""

    def __init__(self, node_id: int, od: canopen.ObjectDictionary, eds: str) -> None:
        self.node_id, self.od, self.eds = node_id, od, eds
        self._vars: dict[tuple[int, int], ODVariable | None] = {}
        self._formatters: dict[tuple[int, int], Formatter] = {}
        self._names: dict[tuple[int, int], str] = {}
        self._labels: dict[tuple[int, int, bool], str] = {}
        self._decoders: dict[tuple[int, int], tuple[ODVariable | None, int | None]] = {}

    def variable(self, index: int, sub: int) -> ODVariable | None:
        """The EDS's variable, strictly: a sub-index the EDS does not list is None (canopen
        would invent array members)."""
        key = (index, sub)
        if key not in self._vars:
            obj = self.od.get(index)
            if isinstance(obj, ODVariable):
                var = obj if sub == 0 else None
            elif isinstance(obj, ODRecord | ODArray):
                var = obj.subindices.get(sub)
            else:
                var = None
            self._vars[key] = var
        return self._vars[key]

    def name(self, index: int, sub: int) -> str:
        """canopen's qualified name (``Record.Member``), or ``(not in the EDS)``."""
        key = (index, sub)
        name = self._names.get(key)
        if name is None:
            var = self.variable(index, sub)
            name = self._names[key] = var.qualname if var is not None else "(not in the EDS)"
        return name

    def label(self, index: int, sub: int, short: bool = False) -> str:
        """``0x6041:00 Statusword``; short: ``0x6041 Statusword`` for a plain variable."""
        key = (index, sub, short)
        label = self._labels.get(key)
        if label is None:
            var = self.variable(index, sub)
            plain = short and sub == 0 and isinstance(var, ODVariable) \
                and not isinstance(var.parent, ODRecord | ODArray)
            where = f"0x{index:04X}" if plain else f"0x{index:04X}:{sub:02X}"
            label = self._labels[key] = f"{where} {self.name(index, sub)}"
        return label

    def default(self, index: int, sub: int) -> int | None:
        """The EDS default (``$NODEID`` resolved for this node), None if there is none."""
        var = self.variable(index, sub)
        if var is None or not isinstance(var.default, int):
            return None
        return var.default + self.node_id if var.relative else var.default

    def size(self, index: int, sub: int) -> int | None:
        """Bytes of a fixed-size object, None for others and unknown objects."""
        var = self.variable(index, sub)
        if var is None or var.data_type not in ODVariable.STRUCT_TYPES:
            return None
        return ODVariable.STRUCT_TYPES[var.data_type].size

    def decode(self, index: int, sub: int, raw: bytes) -> Value:
        """A transferred value through the OD variable's ``decode_raw``; a fixed-size value
        sent in a longer expedited frame is cut to its size (a shorter one stays bytes);
        unknown objects of up to 8 bytes are an unsigned integer, longer ones stay bytes."""
        key = (index, sub)
        how = self._decoders.get(key)
        if how is None:
            how = self._decoders[key] = (self.variable(index, sub), self.size(index, sub))
        var, size = how
        if var is None:
            return int.from_bytes(raw, "little") if 0 < len(raw) <= 8 else bytes(raw)
        if size is not None:
            if len(raw) < size:
                return bytes(raw)
            raw = raw[:size]
        try:
            return var.decode_raw(bytes(raw))
        except (canopen.ObjectDictionaryError, ValueError):
            return bytes(raw)

    def show(self, index: int, sub: int, value: Value) -> str:
        if isinstance(value, bytes | bytearray) and index == 0x2100:  # a location table
            # (imported here: firmware_model reads this module, and hal_hil.tables would bring
            # the host's trajectory and dynamics with it)
            from hal_hil.tables import location_table_text
            table = location_table_text(bytes(value))
            if table is not None:
                return f"{_plain(value)} ({table})"
        if isinstance(value, bytes | bytearray | str):
            return _plain(value)
        return self.formatter(index, sub)(value)

    def formatter(self, index: int, sub: int) -> Formatter:
        """How a value of this object prints; the value has the object's type (a number: what
        a PDO carries; :meth:`show` takes any value)."""
        key = (index, sub)
        fmt = self._formatters.get(key)
        if fmt is None:
            fmt = self._formatters[key] = self._make_formatter(index, sub)
        return fmt

    def _make_formatter(self, index: int, sub: int) -> Formatter:
        var = self.variable(index, sub)
        dtype = var.data_type if var is not None else None
        if index == 0x6041 and sub == 0:
            return statusword_text
        if index == 0x6040 and sub == 0:
            return Memo(lambda v: f"0x{v:04X} ({controlword_command(v)})")
        if index in (0x6060, 0x6061) and sub == 0:
            return Memo(lambda v: f"{v} ({mode_name(v)})")
        if index == 0x603F and sub == 0:
            return Memo(lambda v: f"0x{v:04X} ({emcy_meaning(v) if v else 'no error'})")
        if index == 0x1003 and sub >= 1:
            return lambda v: f"0x{v:08X} ({emcy_meaning(v & 0xFFFF)})"
        if index == 0x1016 and sub >= 1:
            return lambda v: f"0x{v:08X} (node {v >> 16 & 0x7F}, {v & 0xFFFF} ms)"
        if is_pdo_comm(index) and sub == 1:
            return lambda v: (f"0x{v:08X} ({'disabled' if v >> 31 & 1 else 'enabled'}"
                              f", COB-ID 0x{v & 0x7FF:03X})")
        if is_pdo_map(index) and sub >= 1:
            return self._mapping_entry
        if dtype == datatypes.REAL32:
            return lambda v: f"{v:.7g}"
        if dtype == datatypes.REAL64:
            return lambda v: f"{v:.15g}"
        if dtype in UNSIGNED and is_hex(index, sub):
            digits = 2 * (self.size(index, sub) or 1)
            return lambda v: f"0x{v:0{digits}X}"
        if var is None:
            return lambda v: f"{v} (0x{v:X})"
        return str

    def _mapping_entry(self, word: int) -> str:
        if word == 0:
            return "0x00000000 (none)"
        index, sub, bits = word >> 16, word >> 8 & 0xFF, word & 0xFF
        what = "dummy" if 0 < index < 0x20 else self.label(index, sub)
        return f"0x{word:08X} ({what}, {bits} bits)"
