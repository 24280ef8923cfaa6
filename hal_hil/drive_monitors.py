"""The host's hand on a drive's hardware on-monitors (docs/protocol.md, "Hardware on-monitors").

:func:`arm` defines monitor ``n`` of a joint's drive from SI values (a position or following
error in the joint's unit, a velocity per second, a torque in N m: converted with the joint's
scaling and the drive's rated torque 0x6076) and sets its enabled bit in 0x2810. :func:`disarm`
clears the bit. Neither is real-time work: both are SDO transfers, for the set-up before a move.
A drive whose EDS has no monitor ``n`` is refused with a :class:`MasterError` saying so, so that
the caller monitors in software instead. :func:`tripped` reads which monitors have tripped
(0x2811), :func:`trip_number` tells a trip's EMCY code from others.
"""

from __future__ import annotations

from hal_hil import drive_sdo
from hal_hil.drive_sdo import MasterError
from hal_hil.joint_link import JointLink

MONITOR_TABLE, MONITORS_ENABLED, MONITORS_TRIPPED = 0x2800, 0x2810, 0x2811
EMCY_TRIPPED = 0xFF20  # + the monitor's number
QUANTITIES = {"position": 0x6064, "velocity": 0x606C, "torque": 0x6077,
              "following_error": 0x60F4}
COMPARISONS = {">": 1, "<": 2, "abs>": 3}  # (the drive's: above, below, magnitude above)
ACTIONS = {"report": 0, "halt": 1, "quick_stop": 2}


def _drive_units(link: JointLink, quantity: str, value: float) -> int:
    if quantity == "torque":
        return round(value / link.rated_torque * 1000.0)  # thousandths of 0x6076
    return round(value * link.cfg.counts_per_unit)  # counts, counts/s


def arm(link: JointLink, n: int, quantity: str, comparison: str, threshold: float,
        action: str = "quick_stop") -> None:
    """Define monitor ``n`` on ``link``'s drive and enable it (0x2810 bit ``n``)."""
    define(link, n, quantity, comparison, threshold, action)
    enable(link, n)


def define(link: JointLink, n: int, quantity: str, comparison: str, threshold: float,
           action: str = "quick_stop") -> None:
    """Define monitor ``n`` on ``link``'s drive, left disabled (a definition is refused
    while the monitor is enabled, so an enabled one is disabled first)."""
    who = drive_sdo.who(link)
    if not 0 <= n < link.caps.hardware_monitors:
        raise MasterError(f"{who} has no hardware monitor {n} (its EDS lists "
                          f"{link.caps.hardware_monitors}): monitor in software")
    for what, table, key in (("quantity", QUANTITIES, quantity),
                             ("comparison", COMPARISONS, comparison),
                             ("action", ACTIONS, action)):
        if key not in table:
            raise MasterError(f"{who}: hardware monitor {what} {key!r} is not one of "
                              f"{', '.join(table)}")
    enabled = int(drive_sdo.read(link, MONITORS_ENABLED))
    if enabled & (1 << n):  # a definition is refused while enabled: disable first
        drive_sdo.write(link, MONITORS_ENABLED, 0, enabled & ~(1 << n))
    index = MONITOR_TABLE + n
    drive_sdo.write(link, index, 1, QUANTITIES[quantity])
    drive_sdo.write(link, index, 2, COMPARISONS[comparison])
    drive_sdo.write(link, index, 3, _drive_units(link, quantity, threshold))
    drive_sdo.write(link, index, 4, ACTIONS[action])


def enable(link: JointLink, n: int) -> None:
    """Set monitor ``n``'s enabled bit (the seed: if already on, nothing)."""
    enabled = int(drive_sdo.read(link, MONITORS_ENABLED))
    if not enabled & (1 << n):
        drive_sdo.write(link, MONITORS_ENABLED, 0, enabled | (1 << n))


def disarm(link: JointLink, n: int) -> None:
    """Clear monitor ``n``'s enabled bit (its tripped bit with it; a halt it held ends)."""
    enabled = int(drive_sdo.read(link, MONITORS_ENABLED))
    drive_sdo.write(link, MONITORS_ENABLED, 0, enabled & ~(1 << n))


def tripped(link: JointLink) -> int:
    """0x2811: bit n set for each monitor that tripped since it was enabled."""
    return int(drive_sdo.read(link, MONITORS_TRIPPED))


def trip_number(code: int) -> int | None:
    """The monitor an EMCY code reports tripping, or None for any other code."""
    n = code - EMCY_TRIPPED
    return n if 0 <= n < 16 else None
