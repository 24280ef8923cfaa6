"""CiA 301 / CiA 402 facts the decoder names things with, kept as data.

Sources: CiA 301 4.2 (tables 21 and 22: emergency error codes, error register; table 22 SDO
abort codes; 7.2.8 NMT), CiA 402-2 / IEC 61800-7-201 (drive error codes, controlword), and
this project's drive (docs/protocol.md: 0xFF10 SYNC lost, 0xFF20-0xFF23 hardware monitor n
tripped, 0x6320 refused RPDO value).
"""

from __future__ import annotations

# ---- NMT (CiA 301 7.2.8.3.1) -------------------------------------------------------------
NMT_COMMANDS = {0x01: "start", 0x02: "stop", 0x80: "enter pre-operational",
                0x81: "reset node", 0x82: "reset communication"}
# NMT error control (heartbeat / boot-up / node guarding reply), bits 0-6 of the one byte
NMT_STATES = {0x00: "boot-up", 0x04: "stopped", 0x05: "operational",
              0x7F: "pre-operational"}

# ---- SDO abort codes (CiA 301 table 22) ----------------------------------------------------
SDO_ABORTS = {
    0x05030000: "toggle bit not alternated",
    0x05040000: "SDO protocol timed out",
    0x05040001: "client/server command specifier not valid or unknown",
    0x05040002: "invalid block size (block mode only)",
    0x05040003: "invalid sequence number (block mode only)",
    0x05040004: "CRC error (block mode only)",
    0x05040005: "out of memory",
    0x06010000: "unsupported access to an object",
    0x06010001: "attempt to read a write only object",
    0x06010002: "attempt to write a read only object",
    0x06020000: "object does not exist in the object dictionary",
    0x06040041: "object cannot be mapped to the PDO",
    0x06040042: "the number and length of the objects to be mapped would exceed the PDO "
                "length",
    0x06040043: "general parameter incompatibility reason",
    0x06040047: "general internal incompatibility in the device",
    0x06060000: "access failed due to a hardware error",
    0x06070010: "data type does not match, length of service parameter does not match",
    0x06070012: "data type does not match, length of service parameter too high",
    0x06070013: "data type does not match, length of service parameter too low",
    0x06090011: "sub-index does not exist",
    0x06090030: "invalid value for parameter (download only)",
    0x06090031: "value of parameter written too high (download only)",
    0x06090032: "value of parameter written too low (download only)",
    0x06090036: "maximum value is less than minimum value",
    0x060A0023: "resource not available: SDO connection",
    0x08000000: "general error",
    0x08000020: "data cannot be transferred or stored to the application",
    0x08000021: "data cannot be transferred or stored to the application because of local "
                "control",
    0x08000022: "data cannot be transferred or stored to the application because of the "
                "present device state",
    0x08000023: "object dictionary dynamic generation fails or no object dictionary is "
                "present",
    0x08000024: "no data available",
}


def abort_meaning(code: int) -> str:
    return SDO_ABORTS.get(code, "unknown abort code")


# ---- EMCY error codes (CiA 301 table 21; CiA 402-2 drive codes; this project's drive) -----
EMCY_CODES = {
    0x0000: "error reset or no error",
    0x1000: "generic error",
    0x2000: "current", 0x2100: "current, device input side",
    0x2200: "current inside the device", 0x2300: "current, device output side",
    0x2310: "continuous over current", 0x2320: "short circuit / earth leakage",
    0x2330: "earth leakage", 0x2340: "short circuit",
    0x3000: "voltage", 0x3100: "mains voltage", 0x3110: "mains over-voltage",
    0x3120: "mains under-voltage", 0x3200: "voltage inside the device",
    0x3210: "DC link over-voltage", 0x3220: "DC link under-voltage",
    0x3300: "output voltage",
    0x4000: "temperature", 0x4100: "ambient temperature", 0x4110: "excess ambient temperature",
    0x4200: "device temperature", 0x4210: "excess temperature device",
    0x4300: "drive temperature", 0x4310: "excess temperature drive",
    0x5000: "device hardware", 0x5100: "supply", 0x5500: "data storage",
    0x6000: "device software", 0x6010: "software reset (watchdog)",
    0x6100: "internal software", 0x6200: "user software", 0x6300: "data set",
    0x6320: "parameter error",
    0x7000: "additional modules", 0x7100: "power", 0x7110: "brake chopper",
    0x7120: "motor", 0x7300: "sensor", 0x7310: "speed", 0x7320: "position",
    0x8000: "monitoring", 0x8100: "communication",
    0x8110: "CAN overrun (objects lost)", 0x8120: "CAN in error passive mode",
    0x8130: "life guard error or heartbeat error", 0x8140: "recovered from bus off",
    0x8150: "CAN-ID collision",
    0x8200: "protocol error", 0x8210: "PDO not processed due to length error",
    0x8220: "PDO length exceeded",
    0x8230: "DAM MPDO not processed, destination object not available",
    0x8240: "unexpected SYNC data length", 0x8250: "RPDO timeout",
    0x8300: "torque control", 0x8311: "excess torque", 0x8400: "velocity speed controller",
    0x8500: "position controller", 0x8600: "positioning controller",
    0x8611: "following error", 0x8612: "reference limit", 0x8700: "sync controller",
    0x9000: "external error",
    0xF000: "additional functions",
    0xFF00: "device specific",
    0xFF10: "SYNC lost (manufacturer-specific, hal-hil drive)",
    **{0xFF20 + n: f"hardware monitor {n} tripped (manufacturer-specific, hal-hil drive)"
       for n in range(16)},
}


def emcy_meaning(code: int) -> str:
    """The most specific name: the code itself, else its sub-class (0xNN00), else its class
    (0xN000)."""
    for mask in (0xFFFF, 0xFFF0, 0xFF00, 0xF000):
        name = EMCY_CODES.get(code & mask)
        if name is not None:
            return name if mask == 0xFFFF else f"{name} (class 0x{code & mask:04X})"
    return "unknown error code"


# Error register 0x1001 (CiA 301 table 48)
ERROR_REGISTER_BITS = ("generic", "current", "voltage", "temperature", "communication",
                       "device profile", "reserved", "manufacturer")


def error_register_bits(register: int) -> list[str]:
    return [name for bit, name in enumerate(ERROR_REGISTER_BITS) if register >> bit & 1]


# ---- CiA 402 controlword commands (device-side decode, most specific first) ----------------
CONTROLWORD_COMMANDS = (
    (0x0080, 0x0080, "fault reset"),
    (0x0082, 0x0000, "disable voltage"),
    (0x0086, 0x0002, "quick stop"),
    (0x0087, 0x0006, "shutdown"),
    (0x008F, 0x0007, "switch on"),
    (0x008F, 0x000F, "enable operation"),
)


def controlword_command(cw: int) -> str:
    name = next((n for mask, value, n in CONTROLWORD_COMMANDS if cw & mask == value), "?")
    return name + (" + halt" if cw & 0x0100 else "")


# ---- how values print -----------------------------------------------------------------------
# Unsigned objects shown in hex (bit fields, COB-IDs, codes); other integers print in decimal.
# PDO communication sub 1 and mapping subs 1..8 are hex too (see values.is_hex).
HEX_OBJECTS = frozenset({0x1000, 0x1001, 0x1003, 0x1005, 0x1014, 0x1016, 0x1018, 0x1029,
                         0x1200, 0x1280, 0x603F, 0x6040, 0x6041, 0x6502, 0x60FD, 0x60FE,
                         0x2300, 0x2310, 0x2314})
# PDO parameter ranges (CiA 301 7.5.2.35-7.5.2.38)
RPDO_COMM, RPDO_MAP, TPDO_COMM, TPDO_MAP = 0x1400, 0x1600, 0x1800, 0x1A00
PDO_RANGE = 0x200  # 512 PDOs of each kind
COB_INVALID, COB_NO_RTR, COB_29BIT = 1 << 31, 1 << 30, 1 << 29
