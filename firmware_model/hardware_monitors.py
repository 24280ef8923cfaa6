"""Hardware on-monitors: conditions the drive itself checks at servo rate (issue 12).

The seed: "To enable a hardware monitor, ... look at the device enabled bit. If already on,
return. If not, turn on. ... To disable a hardware monitor, clear its enabled bit." Such a
monitor is checked by the servo, not by the interpreter, so the joint stops within one servo
tick of the condition instead of within a SYNC period and the host's reaction.

A drive has ``COUNT`` monitors. Each monitors one actual value (``SOURCES``: actual position,
velocity, torque, following error, in the object's own units), compares it with a threshold
(``ABOVE``, ``BELOW``, ``MAGNITUDE_ABOVE``), and when the comparison holds while the monitor is
enabled it trips: once, until it is disabled or enabled again. Tripping does the monitor's
``action`` (``REPORT`` only, ``HALT`` the joint in Operation enabled, or ``QUICK_STOP``) and is
reported (the node: EMCY ``EMCY_TRIPPED + i``, bit i of 0x2811, statusword bit 15). The host
then runs the monitor's conclusion. docs/protocol.md section "Hardware on-monitors" has the
objects.

Pure logic: the values come from getters the node binds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

COUNT: Final = 4
ABOVE: Final = 1
BELOW: Final = 2
MAGNITUDE_ABOVE: Final = 3
REPORT: Final = 0
HALT: Final = 1
QUICK_STOP: Final = 2
EMCY_TRIPPED: Final = 0xFF20  # + the monitor's number (manufacturer-specific EMCY codes)
# what may be monitored (sub-index 0): actual position, velocity, torque, following error
SOURCES: Final = frozenset({0x6064, 0x606C, 0x6077, 0x60F4})


@dataclass
class Monitor:
    source: int = 0  # the monitored object's index (0: none)
    comparison: int = ABOVE
    threshold: int = 0
    action: int = REPORT
    read: Callable[[], int] | None = None  # the source's getter, bound by the node

    def holds(self, v: int) -> bool:
        if self.comparison == ABOVE:
            return v > self.threshold
        if self.comparison == BELOW:
            return v < self.threshold
        return abs(v) > self.threshold


class MonitorTable:
    """The drive's monitors, their enabled bits and their tripped bits."""

    def __init__(self) -> None:
        self.monitors = [Monitor() for _ in range(COUNT)]
        self.enabled = 0  # bit i: monitor i enabled
        self.tripped = 0  # bit i: monitor i tripped since it was enabled

    def set_enabled(self, mask: int) -> None:
        """A monitor enabled anew starts untripped; a disabled one is untripped."""
        newly = mask & ~self.enabled
        self.tripped &= mask & ~newly
        self.enabled = mask

    def check(self) -> list[tuple[int, int]]:
        """The monitors that trip now (enabled, not yet tripped, a source defined, their
        condition holds), each with the value it tripped at."""
        fired = []
        for i, m in enumerate(self.monitors):
            bit = 1 << i
            if self.enabled & bit and not self.tripped & bit and m.read is not None:
                v = m.read()
                if m.holds(v):
                    self.tripped |= bit
                    fired.append((i, v))
        return fired

    def halting(self) -> bool:
        """A tripped, still enabled monitor holds its joint halted."""
        return any(self.tripped & (1 << i) and m.action == HALT
                   for i, m in enumerate(self.monitors))
