"""The CiA 402 power drive state machine, as pure logic.

No bus, no clock, no physics: the drive feeds it controlwords, fault signals and two facts about
the motor (has the stop ramp finished, is the brake closed), and reads back the state, the
statusword bits of the state, and what the power stage must do. Keeping it pure is what lets the
transition table be tested case by case and the machine be fuzzed with arbitrary controlwords.

Transitions that leave a state with the brake released (Operation enabled, Quick stop active,
Fault reaction active) for a state with the brake applied are not instantaneous on a drive with
a holding brake: the motor first stops on the ramp the option code names, then the brake is
commanded closed while the motor still holds torque, and only once the brake has closed is the
power stage switched off and the new state entered. While that happens the machine keeps its
current state and carries a :class:`PendingTransition`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, IntEnum
from typing import Final


class State(IntEnum):
    """The eight CiA 402 states (plus Start, the power-on pseudo state)."""

    START = 0
    NOT_READY_TO_SWITCH_ON = 1
    SWITCH_ON_DISABLED = 2
    READY_TO_SWITCH_ON = 3
    SWITCHED_ON = 4
    OPERATION_ENABLED = 5
    QUICK_STOP_ACTIVE = 6
    FAULT_REACTION_ACTIVE = 7
    FAULT = 8


# Statusword bits 0..6 for each state (CiA 402 table; bit 4 voltage enabled is added separately).
STATE_BITS: Final[dict[State, int]] = {
    State.START: 0x0000,
    State.NOT_READY_TO_SWITCH_ON: 0x0000,
    State.SWITCH_ON_DISABLED: 0x0040,
    State.READY_TO_SWITCH_ON: 0x0021,
    State.SWITCHED_ON: 0x0023,
    State.OPERATION_ENABLED: 0x0027,
    State.QUICK_STOP_ACTIVE: 0x0007,
    State.FAULT_REACTION_ACTIVE: 0x000F,
    State.FAULT: 0x0008,
}

# (mask, value) to recognise a state from a statusword, as a master does.
STATE_MASKS: Final[dict[State, tuple[int, int]]] = {
    State.NOT_READY_TO_SWITCH_ON: (0x4F, 0x00),
    State.SWITCH_ON_DISABLED: (0x4F, 0x40),
    State.READY_TO_SWITCH_ON: (0x6F, 0x21),
    State.SWITCHED_ON: (0x6F, 0x23),
    State.OPERATION_ENABLED: (0x6F, 0x27),
    State.QUICK_STOP_ACTIVE: (0x6F, 0x07),
    State.FAULT_REACTION_ACTIVE: (0x4F, 0x0F),
    State.FAULT: (0x4F, 0x08),
}

BRAKE_RELEASED_STATES: Final = frozenset(
    {State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE})
POWER_ON_STATES: Final = frozenset({State.SWITCHED_ON, *BRAKE_RELEASED_STATES})
_FAULT_REACTION_ACTIVE: Final = State.FAULT_REACTION_ACTIVE  # (an Enum attribute look-up is slow)
# statusword bit 5 (quick stop) reads 0 in these (CiA 402: it is active low)
_QUICK_STOP_BIT_CLEAR: Final = frozenset({State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE,
                                   State.FAULT, State.NOT_READY_TO_SWITCH_ON,
                                   State.SWITCH_ON_DISABLED})


def state_from_statusword(statusword: int) -> State | None:
    """Decode a statusword the way a master does; None if it matches no state."""
    for state, (mask, value) in STATE_MASKS.items():
        if statusword & mask == value:
            return state
    return None


class Command(Enum):
    """Device-side controlword commands."""

    NONE = "none"
    SHUTDOWN = "shutdown"
    SWITCH_ON = "switch on"
    SWITCH_ON_ENABLE = "switch on + enable operation"
    DISABLE_VOLTAGE = "disable voltage"
    QUICK_STOP = "quick stop"
    DISABLE_OPERATION = "disable operation"
    ENABLE_OPERATION = "enable operation"
    FAULT_RESET = "fault reset"


CW_SWITCH_ON: Final = 0x0001
CW_ENABLE_VOLTAGE: Final = 0x0002
CW_QUICK_STOP: Final = 0x0004  # active low
CW_ENABLE_OPERATION: Final = 0x0008
CW_FAULT_RESET: Final = 0x0080
CW_HALT: Final = 0x0100


def decode_command(controlword: int, previous: int) -> Command:
    """Decode a controlword by mask, most specific pattern first.

    Fault reset is the rising edge of bit 7 only: a controlword that keeps bit 7 set is not a
    new reset, and while bit 7 is set no other command is recognised (every pattern below
    requires bit 7 clear).
    """
    if controlword & CW_FAULT_RESET:
        if not previous & CW_FAULT_RESET:
            return Command.FAULT_RESET
        return Command.NONE
    if controlword & 0x0082 == 0x0000:
        return Command.DISABLE_VOLTAGE
    if controlword & 0x0086 == 0x0002:
        return Command.QUICK_STOP
    if controlword & 0x0087 == 0x0006:
        return Command.SHUTDOWN
    if controlword & 0x008F == 0x0007:
        return Command.SWITCH_ON  # also "disable operation" from Operation enabled
    if controlword & 0x008F == 0x000F:
        return Command.ENABLE_OPERATION  # also "switch on + enable operation" from RTSO
    return Command.NONE  # pragma: no cover - the patterns above cover every value


class StopRamp(Enum):
    """How the motor is brought to standstill on the way out of a brake-released state."""

    NONE = "none"  # disable drive function at once: the motor coasts, the brake closes
    HOLD = "hold"  # no ramp; hold position while the brake closes (disable voltage)
    SLOW_DOWN = "slow down ramp"  # 0x6084 profile deceleration
    QUICK_STOP = "quick stop ramp"  # 0x6085
    CURRENT_LIMIT = "current limit"
    VOLTAGE_LIMIT = "voltage limit"


_RAMP_BY_CODE: Final = {0: StopRamp.NONE, 1: StopRamp.SLOW_DOWN, 2: StopRamp.QUICK_STOP,
                 3: StopRamp.CURRENT_LIMIT, 4: StopRamp.VOLTAGE_LIMIT}


def quick_stop_ramp(code: int) -> StopRamp:
    """Ramp named by a 0x605A quick stop option code (codes 5..8 ramp like 1..4)."""
    return _RAMP_BY_CODE[code - 4 if code >= 5 else code]


@dataclass(frozen=True)
class OptionCodes:
    """The option codes that shape transitions (0x605A, 0x605B, 0x605C, 0x605E)."""

    quick_stop: int = 2
    shutdown: int = 0
    disable_operation: int = 1
    fault_reaction: int = 2


@dataclass
class PendingTransition:
    """A transition that waits for standstill and a closed brake before it takes effect.

    It has two phases: ramping (the motor follows ``ramp`` to standstill, brake still open),
    then braking (the brake is commanded closed; the motor holds torque unless the ramp is
    ``NONE``, which means coast). It completes once the brake has closed.
    """

    number: int
    target: State
    ramp: StopRamp
    braking: bool = False


class PowerStateMachine:
    """CiA 402 power state machine of one axis.

    Drive it with :meth:`controlword` (each received controlword), :meth:`fault` (a fault
    signal) and :meth:`update` (once per servo tick with the motor's facts). Read
    :attr:`state`, :attr:`pending`, :attr:`last_transition` and the derived properties.
    """

    def __init__(self, options: OptionCodes | None = None) -> None:
        self.options = options or OptionCodes()
        self.state = State.NOT_READY_TO_SWITCH_ON  # transition 0 happens at construction
        self.pending: PendingTransition | None = None
        self.last_transition: int | None = 0
        self.transitions: list[int] = [0]  # every transition taken, for tests and logs
        self._last_cw = 0
        self.quick_stop_done = False  # standstill reached in Quick stop active

    # ---- inputs --------------------------------------------------------------------------
    def controlword(self, cw: int, fault_persists: bool = False) -> Command:
        """Apply one received controlword; returns the decoded command."""
        cmd = decode_command(cw, self._last_cw)
        self._last_cw = cw
        self._apply(cmd, fault_persists)
        return cmd

    def fault(self) -> None:
        """A fault signal: transition 13 to Fault reaction active (unless already faulted)."""
        if self.state in (State.FAULT_REACTION_ACTIVE, State.FAULT):
            return
        released = self.state in BRAKE_RELEASED_STATES
        ramp = _RAMP_BY_CODE[self.options.fault_reaction] if released else StopRamp.NONE
        # A brake already closing stays closing: the fault must not open it again.
        braking = ramp is StopRamp.NONE or (self.pending is not None and self.pending.braking)
        self._fra_powered = self.state in POWER_ON_STATES
        self._enter(13, State.FAULT_REACTION_ACTIVE)
        self.pending = PendingTransition(14, State.FAULT, ramp, braking)

    def command(self, cmd: Command) -> None:
        """Apply a command that did not come in a controlword (a local reaction such as a lost
        heartbeat per 0x6007): the controlword edge detection is left as it is."""
        self._apply(cmd, fault_persists=False)

    def update(self, stopped: bool, brake_closed: bool) -> None:
        """Take the automatic transitions (1, 12, 14) and finish pending ones.

        ``stopped``: the stop ramp has finished and the motor is at standstill.
        ``brake_closed``: the brake has closed (its engage delay has run out).
        """
        if self.state == State.NOT_READY_TO_SWITCH_ON:
            self._enter(1, State.SWITCH_ON_DISABLED)  # self-test done, communication active
            return
        code = self.options.quick_stop
        if self.state == State.QUICK_STOP_ACTIVE and self.pending is None \
                and (stopped or code == 0):
            self.quick_stop_done = True
            if code <= 4:  # (re-checked every tick: 0x605A may change while in QSA)
                # Codes 0..4: automatic transition 12 once the quick stop is done
                # (code 0 disables the drive function at once: the motor coasts, brake closes).
                ramp = StopRamp.NONE if code == 0 else StopRamp.HOLD
                self.pending = PendingTransition(12, State.SWITCH_ON_DISABLED, ramp, True)
        p = self.pending
        if p is None:
            return
        if not p.braking and (stopped or p.ramp in (StopRamp.NONE, StopRamp.HOLD)):
            p.braking = True
        if p.braking and brake_closed:
            self.pending = None
            self._enter(p.number, p.target)

    # ---- derived outputs ------------------------------------------------------------------
    _fra_powered = False  # Fault reaction active entered from a state with power on

    @property
    def power_on(self) -> bool:
        """High-level power applied (statusword bit 4, voltage enabled)."""
        state = self.state
        if state is _FAULT_REACTION_ACTIVE:
            return self._fra_powered
        return state in POWER_ON_STATES

    @property
    def brake_release_allowed(self) -> bool:
        """The brake may be open only here, and not once a transition has begun to close it."""
        if self.state not in BRAKE_RELEASED_STATES:
            return False
        return self.pending is None or not self.pending.braking

    @property
    def stop_ramp(self) -> StopRamp | None:
        """The ramp the motor must follow now, or None when it follows its set points."""
        if self.pending is not None:
            if self.pending.braking and self.pending.ramp is not StopRamp.NONE:
                return StopRamp.HOLD
            return self.pending.ramp
        if self.state == State.QUICK_STOP_ACTIVE:
            return quick_stop_ramp(self.options.quick_stop)
        return None

    @property
    def drive_function_enabled(self) -> bool:
        """The servo produces torque (in Operation enabled, while stopping and braking)."""
        if self.state not in BRAKE_RELEASED_STATES:
            return False
        ramp = self.stop_ramp
        return ramp is not StopRamp.NONE

    @property
    def statusword_state_bits(self) -> int:
        """Bits 0..6 for the state, with bit 4 (voltage enabled) and bit 5 (quick stop): a
        table look-up (every TPDO with the statusword asks), made by :func:`_state_bits`."""
        state = self.state
        if state is _FAULT_REACTION_ACTIVE:
            return _FRA_BITS[self._fra_powered]
        return _STATE_WORD_BITS[state]

    # ---- internals -------------------------------------------------------------------------
    def _enter(self, number: int, target: State) -> None:
        if target == State.QUICK_STOP_ACTIVE:
            self.quick_stop_done = False
        self.state = target
        self.last_transition = number
        self.transitions.append(number)

    def _leave_released(self, number: int, target: State, ramp: StopRamp) -> None:
        """Start a transition out of a brake-released state (completes in update()).

        A transition already under way keeps its brake closing (a repeated or changed command
        must not open the brake again or restart its delay); one without a ramp starts closing
        the brake at once.
        """
        p = self.pending
        braking = (p is not None and p.braking) or ramp in (StopRamp.NONE, StopRamp.HOLD)
        self.pending = PendingTransition(number, target, ramp, braking)

    def _apply(self, cmd: Command, fault_persists: bool) -> None:
        s = self.state
        p = self.pending
        if cmd is Command.NONE or s in (State.START, State.NOT_READY_TO_SWITCH_ON):
            return
        if s == State.FAULT_REACTION_ACTIVE:
            return  # only the automatic transition 14 leaves it
        if s == State.FAULT:
            if cmd is Command.FAULT_RESET and not fault_persists:
                self._enter(15, State.SWITCH_ON_DISABLED)
            return
        if s == State.SWITCH_ON_DISABLED:
            if cmd is Command.SHUTDOWN:
                self._enter(2, State.READY_TO_SWITCH_ON)
        elif s == State.READY_TO_SWITCH_ON:
            if cmd is Command.SWITCH_ON:
                self._enter(3, State.SWITCHED_ON)
            elif cmd is Command.ENABLE_OPERATION:
                self._enter(3, State.SWITCHED_ON)  # "switch on + enable operation", chained
                self._enter(4, State.OPERATION_ENABLED)
            elif cmd in (Command.DISABLE_VOLTAGE, Command.QUICK_STOP):
                self._enter(7, State.SWITCH_ON_DISABLED)
        elif s == State.SWITCHED_ON:
            if cmd is Command.ENABLE_OPERATION:
                self._enter(4, State.OPERATION_ENABLED)
            elif cmd is Command.SHUTDOWN:
                self._enter(6, State.READY_TO_SWITCH_ON)
            elif cmd in (Command.DISABLE_VOLTAGE, Command.QUICK_STOP):
                self._enter(10, State.SWITCH_ON_DISABLED)
        elif s == State.OPERATION_ENABLED:
            if p is not None and (p.braking or p.number == 9):
                return  # the motor stands and the brake is closing (or disable voltage is
                #         under way): nothing but a fault interrupts that
            if cmd is Command.QUICK_STOP:
                self.pending = None
                self._enter(11, State.QUICK_STOP_ACTIVE)
            elif cmd is Command.DISABLE_VOLTAGE:
                self._leave_released(9, State.SWITCH_ON_DISABLED, StopRamp.HOLD)
            elif cmd is Command.ENABLE_OPERATION:
                self.pending = None  # a pending 5 or 8 still ramping is cancelled
            elif cmd is Command.SWITCH_ON:
                if p is not None and p.number == 5:
                    return  # the same command again: already under way
                ramp = StopRamp.SLOW_DOWN if self.options.disable_operation else StopRamp.NONE
                self._leave_released(5, State.SWITCHED_ON, ramp)
            elif cmd is Command.SHUTDOWN:
                if p is not None and p.number == 8:
                    return
                ramp = StopRamp.SLOW_DOWN if self.options.shutdown else StopRamp.NONE
                self._leave_released(8, State.READY_TO_SWITCH_ON, ramp)
        elif s == State.QUICK_STOP_ACTIVE:
            if cmd is Command.DISABLE_VOLTAGE:
                if p is None or not p.braking:
                    self._leave_released(12, State.SWITCH_ON_DISABLED, StopRamp.HOLD)
            elif cmd is Command.ENABLE_OPERATION and self.options.quick_stop >= 5 and p is None:
                self._enter(16, State.OPERATION_ENABLED)


# The transition table of IEC 61800-7 / CiA 402 as data: number -> (from, to).
TRANSITIONS: Final[dict[int, tuple[State, State]]] = {
    0: (State.START, State.NOT_READY_TO_SWITCH_ON),
    1: (State.NOT_READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED),
    2: (State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON),
    3: (State.READY_TO_SWITCH_ON, State.SWITCHED_ON),
    4: (State.SWITCHED_ON, State.OPERATION_ENABLED),
    5: (State.OPERATION_ENABLED, State.SWITCHED_ON),
    6: (State.SWITCHED_ON, State.READY_TO_SWITCH_ON),
    7: (State.READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED),
    8: (State.OPERATION_ENABLED, State.READY_TO_SWITCH_ON),
    9: (State.OPERATION_ENABLED, State.SWITCH_ON_DISABLED),
    10: (State.SWITCHED_ON, State.SWITCH_ON_DISABLED),
    11: (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE),
    12: (State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED),
    13: (State.START, State.FAULT_REACTION_ACTIVE),  # from any state
    14: (State.FAULT_REACTION_ACTIVE, State.FAULT),
    15: (State.FAULT, State.SWITCH_ON_DISABLED),
    16: (State.QUICK_STOP_ACTIVE, State.OPERATION_ENABLED),
}


def _state_bits(state: State, powered: bool) -> int:
    """Statusword bits 0..6: the state's pattern, bit 4 while high voltage is applied, bit 5
    (quick stop, active low) outside the states that clear it."""
    bits = STATE_BITS[state]
    if powered:
        bits |= 0x0010
    if state not in _QUICK_STOP_BIT_CLEAR:
        bits |= 0x0020
    return bits


_STATE_WORD_BITS: Final = {s: _state_bits(s, s in POWER_ON_STATES) for s in State}
_FRA_BITS: Final = {p: _state_bits(State.FAULT_REACTION_ACTIVE, p) for p in (False, True)}
