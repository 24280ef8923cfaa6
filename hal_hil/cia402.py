"""CiA 402 as the host needs it, kept as data: controlword commands, statusword decoding,
modes of operation. No I/O.

One table per fact, as canopen's ``profiles/p402.py`` keeps them, so that no other host module
writes a controlword or masks a statusword with a literal. Values are CiA 402-2 (IEC 61800-7-201)
section 6.2.1 (controlword, statusword) and 6.3 (modes of operation).
"""

from __future__ import annotations

from enum import Enum

# ---- controlword commands (bits 0-3 and 7; bit 8 halt) -------------------------------------
SHUTDOWN = 0x0006  # -> Ready to switch on (transitions 2, 6, 8)
SWITCH_ON = 0x0007  # -> Switched on (3); from Operation enabled: disable operation (5)
ENABLE_OPERATION = 0x000F  # -> Operation enabled (4, 16)
DISABLE_VOLTAGE = 0x0000  # -> Switch on disabled (7, 9, 10, 12)
QUICK_STOP = 0x0002  # -> Quick stop active (11); elsewhere like disable voltage
FAULT_RESET = 0x0080  # rising edge: Fault -> Switch on disabled (15)
HALT = 0x0100  # bit 8, or-ed into a command

# ---- statusword bits that are defined in every mode -----------------------------------------
SW_VOLTAGE_ENABLED = 0x0010
SW_WARNING = 0x0080
SW_REMOTE = 0x0200
SW_TARGET_REACHED = 0x0400  # bit 10: defined by the profile modes (PP, PV, homing), not CSP
SW_INTERNAL_LIMIT = 0x0800
SW_OPERATION_MODE_SPECIFIC = 0x1000  # bit 12: in CSP "drive follows the command value"
SW_FOLLOWING_ERROR = 0x2000  # bit 13 in the position modes


class State(Enum):
    """The power state machine's states (CiA 402 figure 8), decoded from the statusword."""

    NOT_READY_TO_SWITCH_ON = "Not ready to switch on"
    SWITCH_ON_DISABLED = "Switch on disabled"
    READY_TO_SWITCH_ON = "Ready to switch on"
    SWITCHED_ON = "Switched on"
    OPERATION_ENABLED = "Operation enabled"
    QUICK_STOP_ACTIVE = "Quick stop active"
    FAULT_REACTION_ACTIVE = "Fault reaction active"
    FAULT = "Fault"
    UNKNOWN = "unknown"


# (mask, value, state): CiA 402 table 30, bits 0-3, 5 and 6
STATES: tuple[tuple[int, int, State], ...] = (
    (0x4F, 0x00, State.NOT_READY_TO_SWITCH_ON),
    (0x4F, 0x40, State.SWITCH_ON_DISABLED),
    (0x6F, 0x21, State.READY_TO_SWITCH_ON),
    (0x6F, 0x23, State.SWITCHED_ON),
    (0x6F, 0x27, State.OPERATION_ENABLED),
    (0x6F, 0x07, State.QUICK_STOP_ACTIVE),
    (0x4F, 0x0F, State.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, State.FAULT),
)

# The power stage may drive the motor (brake released, or about to be).
POWERED = frozenset({State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE,
                     State.FAULT_REACTION_ACTIVE})
# The power stage is off: the drive holds its brake closed (CiA 402 6.2.2: the brake is
# applied before the drive leaves Operation enabled / Quick stop active).
DISABLED = frozenset({State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON, State.SWITCHED_ON,
                      State.NOT_READY_TO_SWITCH_ON, State.FAULT})


def state_of(statusword: int) -> State:
    for mask, value, state in STATES:
        if statusword & mask == value:
            return state
    return State.UNKNOWN


def describe(statusword: int) -> str:
    """``Operation enabled (0x1237)``: what error messages show for a drive."""
    return f"{state_of(statusword).value} (statusword 0x{statusword:04X})"


# ---- modes of operation (0x6060 / 0x6061) ----------------------------------------------------
class Mode:
    NONE = 0
    PROFILE_POSITION = 1
    PROFILE_VELOCITY = 3
    HOMING = 6
    CSP = 8
    CSV = 9
    CST = 10
    SEGMENT_TABLES = -1  # manufacturer-specific (negative): the seed's segment tables


MODE_NAMES = {Mode.NONE: "none", Mode.PROFILE_POSITION: "profile position",
              Mode.PROFILE_VELOCITY: "profile velocity", Mode.HOMING: "homing",
              Mode.CSP: "cyclic synchronous position", Mode.CSV: "cyclic synchronous velocity",
              Mode.CST: "cyclic synchronous torque", Mode.SEGMENT_TABLES: "segment tables"}

# 0x6502 supported drive modes: bit per standard mode (CiA 402 6.3.3); manufacturer modes are
# bits 16-31, where this project's segment tables do not claim a bit (see docs/protocol.md).
SUPPORTED_MODE_BITS = {Mode.PROFILE_POSITION: 0, Mode.PROFILE_VELOCITY: 2, Mode.HOMING: 5,
                       Mode.CSP: 7, Mode.CSV: 8, Mode.CST: 9}


def mode_name(mode: int) -> str:
    return MODE_NAMES.get(mode, f"mode {mode}")


def modes_supported(bits: int) -> set[int]:
    return {m for m, b in SUPPORTED_MODE_BITS.items() if bits >> b & 1}


# Modes in which statusword bit 10 says "target reached" (CiA 402 6.4, 6.5, 6.6)
TARGET_REACHED_MODES = frozenset({Mode.PROFILE_POSITION, Mode.PROFILE_VELOCITY, Mode.HOMING})
