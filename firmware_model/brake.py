"""A holding brake with engage and release delays, as the drive sees it.

The drive commands the brake; the brake takes its datasheet delay to open or close. The drive
must not follow set points until the brake is open, and must hold torque until it has closed
(maxon EPOS4 "holding brake parameters", Nanotec 0x2038): this module only tracks which of the
four phases the brake is in. Object 0x2600:03 shows :attr:`BrakeState` as a number.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Final


class BrakeState(IntEnum):
    ENGAGED = 0
    RELEASING = 1
    RELEASED = 2
    ENGAGING = 3


class Brake:
    """Timing of one holding brake. Times are integer microseconds (virtual-time safe)."""

    def __init__(self, release_delay_us: int = 40_000, engage_delay_us: int = 30_000) -> None:
        self.release_delay_us = release_delay_us
        self.engage_delay_us = engage_delay_us
        self.state = BrakeState.ENGAGED
        self._remaining_us = 0

    @property
    def engaged_command(self) -> bool:
        """The electrical command: True while the brake is told to hold (0x60FE bit 0)."""
        return self.state in COMMANDED_CLOSED

    @property
    def is_open(self) -> bool:
        return self.state == BrakeState.RELEASED

    @property
    def is_closed(self) -> bool:
        return self.state == BrakeState.ENGAGED

    def command(self, release: bool) -> None:
        """Ask for the brake open (True) or closed (False); restarts the delay on a change."""
        if release:
            if self.state in (BrakeState.ENGAGED, BrakeState.ENGAGING):
                self.state = BrakeState.RELEASING
                self._remaining_us = self.release_delay_us
                self._settle()
        elif self.state in (BrakeState.RELEASED, BrakeState.RELEASING):
            self.state = BrakeState.ENGAGING
            self._remaining_us = self.engage_delay_us
            self._settle()

    def step(self, release: bool, dt_us: int) -> None:
        """One servo tick: :meth:`command` then :meth:`advance` (a brake at rest in the
        commanded state returns at once: the common case every tick)."""
        state = self.state
        if state is (_RELEASED if release else _ENGAGED):
            return
        self.command(release)
        self.advance(dt_us)

    def advance(self, dt_us: int) -> None:
        if self.state in (BrakeState.RELEASING, BrakeState.ENGAGING):
            self._remaining_us -= dt_us
            self._settle()

    def _settle(self) -> None:
        if self._remaining_us <= 0:
            if self.state == BrakeState.RELEASING:
                self.state = BrakeState.RELEASED
            elif self.state == BrakeState.ENGAGING:
                self.state = BrakeState.ENGAGED


_RELEASED: Final = BrakeState.RELEASED
_ENGAGED: Final = BrakeState.ENGAGED
COMMANDED_CLOSED: Final = (BrakeState.ENGAGED, BrakeState.ENGAGING)  # the output says "hold"
