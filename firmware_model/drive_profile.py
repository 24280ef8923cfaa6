"""Drive profiles: what kind of CiA 402 drive a node is, as data.

The same firmware can present itself as two different products, so that a master is tested
against more than one vendor's idea of a CiA 402 drive:

* ``FULL_PROFILE`` (the default): hal-hil's own servo drive, ``configs/servo_drive.eds``, with
  the manufacturer objects (segment tables, gains, warning tracks, brake timing) on the bus,
  modes 0, 1 (profile position), 8 (CSP), 10 (cyclic synchronous torque) and the segment-table
  mode -1, swing-time warning tracks, target reached (bit 10) in CSP and the
  manufacturer-specific "brake open" statusword bit 14.
* ``PLAIN_PROFILE``: a standard-only drive, ``configs/plain_drive.eds``: CiA 301 / CiA 402
  objects only, modes 0, 1 and 8, no warning tracks (the master keeps the joint off its limits;
  the software limits 0x607D still act), bit 10 only in profile position and halt, no bit 14.
  The firmware still has its internal parameters (0x2010 counts per unit, 0x2400 gains, 0x2500,
  0x2600 brake delays, ...), set by the rack's commissioning, but they are off the bus: their
  objects come from ``internal_eds`` and an SDO transfer or a PDO mapping naming one is refused
  with 0x06020000 (object does not exist).

A node takes its profile at construction (``ServoNode(..., profile=PLAIN_PROFILE)``); the rack
config names it per joint (``profile: plain``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Final

import canopen

from firmware_model import object_map
from hal_hil.drives import load_dictionary
from hal_hil.project import CONFIGS

DEFAULT_EDS = CONFIGS / "servo_drive.eds"
PLAIN_EDS = CONFIGS / "plain_drive.eds"

MODE_NONE: Final = 0
MODE_PROFILE_POSITION: Final = 1
MODE_CSP: Final = 8
MODE_CST: Final = 10
MODE_SEGMENT_TABLE = -1


@dataclass(frozen=True)
class DriveProfile:
    """One product the firmware can be."""

    name: str
    eds: Path  # the public object dictionary: what a master sees and may address
    # objects the firmware keeps internally but off the bus (added from this EDS where the
    # public one lacks them); None: the public dictionary is all there is
    internal_eds: Path | None
    modes: frozenset[int]  # values 0x6060 accepts (others: abort 0x06090030)
    csp_target_reached: bool  # statusword bit 10 in cyclic synchronous position
    warning_tracks: bool  # swing-time warning tracks 0x2500 deflect the set point
    brake_open_bit: int | None  # statusword bit set while the brake is open (None: none)

    @property
    def brake_open_mask(self) -> int:
        return 0 if self.brake_open_bit is None else 1 << self.brake_open_bit

    def object_dictionary(self, node_id: int, eds: str | Path | None = None
                          ) -> tuple[canopen.ObjectDictionary, frozenset[int]]:
        """A fresh dictionary for one node (values differ per node id) and the indices in it
        that are internal only. ``eds`` replaces the profile's public EDS. (Each EDS file is
        parsed once per process: ``load_dictionary`` copies that parse for the node, since a
        rack builds one dictionary per drive and a test suite one rack per test.)"""
        od = load_dictionary(eds or self.eds, node_id)
        hidden: set[int] = set()
        if self.internal_eds is not None:
            internal = load_dictionary(self.internal_eds, node_id)  # (this node's own copy)
            for index in internal:
                if index not in od:
                    od.add_object(internal[index])  # (its parent becomes this dictionary)
                    hidden.add(index)
        return od, frozenset(hidden)


FULL_PROFILE = DriveProfile(
    name="full",
    eds=DEFAULT_EDS,
    internal_eds=None,
    modes=object_map.FULL.modes,  # (0x6502 is made from the same set)
    csp_target_reached=True,
    warning_tracks=True,
    brake_open_bit=14,
)

PLAIN_PROFILE = DriveProfile(
    name="plain",
    eds=PLAIN_EDS,
    internal_eds=DEFAULT_EDS,
    modes=object_map.PLAIN.modes,
    csp_target_reached=False,
    warning_tracks=False,
    brake_open_bit=None,
)

PROFILES = {p.name: p for p in (FULL_PROFILE, PLAIN_PROFILE)}


def profile_named(name: str) -> DriveProfile:
    """The profile called ``name`` (``full`` or ``plain``); KeyError otherwise."""
    try:
        return PROFILES[name]
    except KeyError:
        raise KeyError(f"unknown drive profile {name!r} (known: "
                       f"{', '.join(sorted(PROFILES))})") from None


__all__ = ["DEFAULT_EDS", "FULL_PROFILE", "MODE_CSP", "MODE_CST", "MODE_NONE",
           "MODE_PROFILE_POSITION", "MODE_SEGMENT_TABLE", "PLAIN_EDS", "PLAIN_PROFILE",
           "PROFILES", "DriveProfile", "profile_named"]
