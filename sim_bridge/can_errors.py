"""CAN fault confinement (ISO 11898-1) for one controller, and SocketCAN's error frames. Pure.

No I/O and no clock: the in-process bus (``inproc_bus.py``) tells a :class:`FaultConfinement`
what happened on the wire and asks it for its state, so the counting rules can be tested on
their own and cannot depend on how the wire is simulated.

Counting, as ISO 11898-1 (fault confinement) states it, for the errors this bus produces:

* a transmitter that sends an error flag: TEC + 8; a receiver that detects an error: REC + 1;
* a frame transmitted without error: TEC - 1 (not below 0); a frame received without error:
  REC - 1 (not below 0), and from above 127 back to a value between 119 and 127 (here 119,
  ``REC_AFTER_PASSIVE``, the standard's choice to make: the widest margin before a receiver
  that came back is error passive again);
* error passive while either counter is above 127; bus-off once TEC is above 255; back to
  error active when both are at most 127; out of bus-off (error active, both counters 0) after
  128 occurrences of 11 consecutive recessive bits.

The rules this bus never exercises are left out on purpose: +8 for a receiver that sees a
dominant bit right after its own error flag, the 14th-dominant-bit rule, and the error-passive
transmitter's ACK-error exception (a node alone on the bus). The bus makes every node detect an
error together, lets no flag run beyond 12 bits and always has an acknowledging receiver, so
none of them applies. REC saturates at 255 (an 8-bit counter, as SocketCAN reports it in
data[7]); TEC keeps counting past 255 into bus-off and is reported as 255.

The state maps to python-can's :class:`can.BusState`: ACTIVE (error active), PASSIVE (error
passive), ERROR (bus-off).

Error frames are reported as Linux does (``linux/can/error.h``): the error class bits in the
CAN id (with ``CAN_ERR_FLAG``), ``CAN_ERR_DLC`` = 8 data bytes: data[1] controller status
(``CAN_ERR_CRTL``), data[2] protocol error type and data[3] its location (``CAN_ERR_PROT``),
data[6]/data[7] TEC/REC (``CAN_ERR_CNT``). One frame per controller and error, with the state
change it caused folded in (``CAN_ERR_CRTL`` or ``CAN_ERR_BUSOFF``, as the SJA1000 driver
reports both in one frame); ``CAN_ERR_CRTL_ACTIVE`` on the way back, and ``CAN_ERR_RESTARTED``
(data all zero) when a controller leaves bus-off.
"""

from __future__ import annotations

from typing import Final

from can import BusState

# ---- linux/can/error.h ------------------------------------------------------------------------
CAN_ERR_FLAG: Final = 0x20000000
CAN_ERR_DLC: Final = 8
CAN_ERR_CRTL: Final = 0x004  # controller problems / data[1]
CAN_ERR_PROT: Final = 0x008  # protocol violations / data[2..3]
CAN_ERR_ACK: Final = 0x020  # received no ACK on transmission
CAN_ERR_BUSOFF: Final = 0x040
CAN_ERR_BUSERROR: Final = 0x080
CAN_ERR_RESTARTED: Final = 0x100
CAN_ERR_CNT: Final = 0x200  # TX error counter / data[6], RX error counter / data[7]
CAN_ERR_CRTL_RX_PASSIVE: Final = 0x10
CAN_ERR_CRTL_TX_PASSIVE: Final = 0x20
CAN_ERR_CRTL_ACTIVE: Final = 0x40
CAN_ERR_PROT_BIT: Final = 0x01
CAN_ERR_PROT_STUFF: Final = 0x04
CAN_ERR_PROT_TX: Final = 0x80  # error occurred on transmission
CAN_ERR_PROT_LOC_CRC_SEQ: Final = 0x08
CAN_ERR_PROT_LOC_ACK: Final = 0x19

# ---- ISO 11898-1 fault confinement ------------------------------------------------------------
PASSIVE_ABOVE: Final = 127
BUS_OFF_ABOVE: Final = 255
REC_MAX: Final = 255
REC_AFTER_PASSIVE: Final = 119
RECOVERY_OCCURRENCES: Final = 128
RECESSIVE_RUN_BITS: Final = 11

# ---- error frame timing, in bits ----------------------------------------------------------------
# hal_hil.can_timing.frame_bits counts a frame up to the end of its intermission; its last 13
# bits are CRC delimiter, ACK slot, ACK delimiter, 7 EOF and 3 intermission bits.
ERROR_DELIMITER_BITS: Final = 8
INTERMISSION_BITS: Final = 3
SUSPEND_TRANSMISSION_BITS: Final = 8  # an error-passive transmitter's wait after its transmission
CRC_FLAG_BITS: Final = 7  # the transmitter's ACK-error flag, the receivers' CRC flags a bit later
FLAG_BITS: Final = 6  # every node's flag at once, superposed


def state_of(tec: int, rec: int) -> BusState:
    """The error state a pair of counters means (bus-off: TEC above 255)."""
    if tec > BUS_OFF_ABOVE:
        return BusState.ERROR
    if tec > PASSIVE_ABOVE or rec > PASSIVE_ABOVE:
        return BusState.PASSIVE
    return BusState.ACTIVE


def errored_frame_bits(frame_bits: int, after_bits: int | None = None) -> int:
    """Bits a frame hit by an error holds the wire, from its SOF to the end of the error
    frame's intermission.

    ``after_bits`` None: a CRC error. The frame runs to its ACK slot (no receiver acknowledges
    a CRC mismatch), the transmitter flags the ACK error from the ACK delimiter and the
    receivers their CRC error one bit later: 7 dominant bits, then the 8-bit error delimiter and
    3 bits of intermission (``frame_bits + 7`` in all). Else the first ``after_bits`` bits of
    the frame, then every node's flag at once (6 bits; the standard's 6 to 12 span comes from
    nodes that only see another's flag), delimiter and intermission (``after_bits + 17``)."""
    if after_bits is None:
        return frame_bits - 11 + CRC_FLAG_BITS + ERROR_DELIMITER_BITS + INTERMISSION_BITS
    return after_bits + FLAG_BITS + ERROR_DELIMITER_BITS + INTERMISSION_BITS


class FaultConfinement:
    """One CAN controller's transmit and receive error counters and its error state.

    Each event method returns the new state when the event changed it, else None."""

    __slots__ = ("occurrences", "rec", "tec")

    def __init__(self) -> None:
        self.tec = 0
        self.rec = 0
        self.occurrences = 0  # of 11 recessive bits, counted while bus-off

    @property
    def state(self) -> BusState:
        return state_of(self.tec, self.rec)

    @property
    def bus_off(self) -> bool:
        return self.tec > BUS_OFF_ABOVE

    def _changed(self, before: BusState) -> BusState | None:
        after = state_of(self.tec, self.rec)
        return after if after is not before else None

    def transmit_error(self) -> BusState | None:
        """This controller's frame was hit and it sent an error flag: TEC + 8."""
        if self.bus_off:
            return None  # sends nothing, so it cannot be hit
        before = self.state
        self.tec += 8
        if self.bus_off:
            self.occurrences = 0
        return self._changed(before)

    def receive_error(self) -> BusState | None:
        """An error detected while receiving: REC + 1 (saturating at 255)."""
        if self.bus_off:
            return None  # off the bus: it sees nothing
        before = self.state
        self.rec = min(REC_MAX, self.rec + 1)
        return self._changed(before)

    def transmit_ok(self) -> BusState | None:
        """A frame of this controller's went out without error: TEC - 1."""
        if self.bus_off or not self.tec:
            return None
        before = self.state
        self.tec -= 1
        return self._changed(before)

    def receive_ok(self) -> BusState | None:
        """A frame received without error: REC - 1, or from above 127 back to 119."""
        if self.bus_off or not self.rec:
            return None
        before = self.state
        self.rec = REC_AFTER_PASSIVE if self.rec > PASSIVE_ABOVE else self.rec - 1
        return self._changed(before)

    def recessive_runs(self, n: int) -> BusState | None:
        """``n`` more occurrences of 11 consecutive recessive bits seen on the bus; in bus-off
        the 128th brings the controller back, error active with both counters 0."""
        if not self.bus_off or n <= 0:
            return None
        self.occurrences += n
        if self.occurrences < RECOVERY_OCCURRENCES:
            return None
        self.tec = self.rec = self.occurrences = 0
        return BusState.ACTIVE

    def runs_to_recovery(self) -> int:
        """Occurrences still needed to leave bus-off (0 when not bus-off)."""
        return max(0, RECOVERY_OCCURRENCES - self.occurrences) if self.bus_off else 0


def controller_status(tec: int, rec: int) -> int:
    """data[1] of a ``CAN_ERR_CRTL`` frame for this pair of counters, as Linux's
    ``can_change_state`` fills it: the bit of the worse of the TX and RX states (both when
    equal), ``CAN_ERR_CRTL_ACTIVE`` for error active."""
    tx, rx = tec > PASSIVE_ABOVE, rec > PASSIVE_ABOVE
    status = 0
    if tx >= rx:
        status |= CAN_ERR_CRTL_TX_PASSIVE if tx else CAN_ERR_CRTL_ACTIVE
    if tx <= rx:
        status |= CAN_ERR_CRTL_RX_PASSIVE if rx else CAN_ERR_CRTL_ACTIVE
    return status


def _counters(data: bytearray, c: FaultConfinement) -> None:
    data[6] = min(c.tec, 255)
    data[7] = c.rec


def bus_error_frame(c: FaultConfinement, transmitter: bool, crc: bool,
                    changed: BusState | None) -> tuple[int, bytes]:
    """(error class bits, 8 data bytes) of the error frame controller ``c`` reports for an
    error on the wire, counted already: a CRC error (the transmitter: no ACK) or a bit error
    (the transmitter) / stuff error (a receiver); the state change it caused folded in."""
    cls = CAN_ERR_PROT | CAN_ERR_BUSERROR | CAN_ERR_CNT
    data = bytearray(CAN_ERR_DLC)
    if crc:
        if transmitter:
            cls |= CAN_ERR_ACK
        data[3] = CAN_ERR_PROT_LOC_ACK if transmitter else CAN_ERR_PROT_LOC_CRC_SEQ
    else:
        data[2] = CAN_ERR_PROT_BIT if transmitter else CAN_ERR_PROT_STUFF
    if transmitter:
        data[2] |= CAN_ERR_PROT_TX
    if changed is BusState.ERROR:
        cls |= CAN_ERR_BUSOFF
    elif changed is not None:
        cls |= CAN_ERR_CRTL
        data[1] = controller_status(c.tec, c.rec)
    _counters(data, c)
    return cls, bytes(data)


def state_frame(c: FaultConfinement, restarted: bool = False) -> tuple[int, bytes]:
    """(error class bits, data) for a state change without an error on the wire: back to
    error active by successful frames (``CAN_ERR_CRTL``), or out of bus-off
    (``CAN_ERR_RESTARTED``, data all zero, as Linux's ``can_restart`` sends it)."""
    if restarted:
        return CAN_ERR_RESTARTED, bytes(CAN_ERR_DLC)
    data = bytearray(CAN_ERR_DLC)
    data[1] = controller_status(c.tec, c.rec)
    _counters(data, c)
    return CAN_ERR_CRTL | CAN_ERR_CNT, bytes(data)
