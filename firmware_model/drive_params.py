"""The drive's parameters: the SI parameters it works from (:class:`DriveParams`), the checks a
parameter write to the object dictionary must pass, and the recomputation of the parameters
(with gains, brake delays, option codes) from the dictionary whenever one was written.

Which objects are parameters is the object map's ``write="param"``; here is what a value must
satisfy beyond its type and limits, and how it is converted (0x2010:01 counts per unit at the
edge, per mille of 0x6076 for torques, ms to us).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from canopen.sdo import SdoAbortedError

from firmware_model.cia402 import OptionCodes
from firmware_model.object_store import ABORT_INVALID_VALUE, ABORT_MAX_LESS_MIN
from firmware_model.swing_time import WarningTrackError, WarningTracks

if TYPE_CHECKING:
    from firmware_model.drive import Drive
    from firmware_model.drive_profile import DriveProfile

@dataclass
class DriveParams:
    """Configuration the drive works from, in SI units (the node converts from the OD)."""

    counts_per_unit: float = 1e6
    tau_max: float = 30.0  # N m (0x6072 per mille x 0x6076 rated torque)
    rated_torque: float = 10.0  # N m
    following_error_window: float = 0.2  # unit; math.inf when 0x6065 = 0xFFFFFFFF
    following_error_timeout_us: int = 50_000
    position_window: float = 0.002
    position_window_time_us: int = 10_000
    profile_velocity: float = 1.0
    profile_acceleration: float = 2.0
    profile_deceleration: float = 2.0
    quick_stop_deceleration: float = 8.0
    sw_min: float = -math.inf
    sw_max: float = math.inf
    # None: no warning tracks (a profile without them)
    tracks: WarningTracks | None = field(
        default_factory=lambda: WarningTracks(-3.0, -2.8, 2.8, 3.0))
    standstill_velocity: float = 0.002
    stop_timeout_us: int = 2_000_000
    halt_option: int = 1
    interpolation_period_us: int = 10_000
    segment_capacity: int = 64


Value = Callable[..., Any]  # store.value(index, sub=0)
Check = Callable[[Value, int, Any], None]


def _positive_scaling(value: Value, sub: int, v: Any) -> None:
    if sub == 1 and not v > 0.0:  # counts per unit
        raise SdoAbortedError(ABORT_INVALID_VALUE)


def _non_negative(value: Value, sub: int, v: Any) -> None:
    if v < 0.0:  # servo gains
        raise SdoAbortedError(ABORT_INVALID_VALUE)


def _ordered_tracks(value: Value, sub: int, v: Any) -> None:
    if sub in (1, 2, 3, 4):
        vals = [value(0x2500, i) for i in (1, 2, 3, 4)]
        vals[sub - 1] = v
        try:
            WarningTracks(*vals)
        except WarningTrackError:
            raise SdoAbortedError(ABORT_INVALID_VALUE) from None


def _ordered_limits(value: Value, sub: int, v: Any) -> None:
    if sub in (1, 2):
        lo, hi = value(0x607D, 1), value(0x607D, 2)
        lo, hi = (v, hi) if sub == 1 else (lo, v)
        if lo > hi:
            raise SdoAbortedError(ABORT_MAX_LESS_MIN)


_CHECKS: dict[int, Check] = {0x2010: _positive_scaling, 0x2400: _non_negative,
                             0x2500: _ordered_tracks, 0x607D: _ordered_limits}


def param_check(index: int) -> Check | None:
    """What a write to parameter ``index`` must satisfy beyond its type and EDS limits (it
    raises the SDO abort), or None."""
    return _CHECKS.get(index)


def apply_params(drive: Drive, value: Value, profile: DriveProfile) -> None:
    """Recompute ``drive``'s SI parameters from the dictionary (``value(index, sub)``)."""
    cpu = value(0x2010, 1)
    rated = value(0x6076) / 1000.0
    fe_window = value(0x6065)
    lo, hi = value(0x607D, 1), value(0x607D, 2)
    period_value, period_index = value(0x60C2, 1), value(0x60C2, 2)
    drive.params = DriveParams(
        counts_per_unit=cpu,
        rated_torque=rated,
        tau_max=value(0x6072) / 1000.0 * rated,
        following_error_window=math.inf if fe_window == 0xFFFFFFFF else fe_window / cpu,
        following_error_timeout_us=value(0x6066) * 1000,
        position_window=value(0x6067) / cpu,
        position_window_time_us=value(0x6068) * 1000,
        profile_velocity=value(0x6081) / cpu,
        profile_acceleration=value(0x6083) / cpu,
        profile_deceleration=value(0x6084) / cpu,
        quick_stop_deceleration=value(0x6085) / cpu,
        sw_min=-math.inf if lo == hi == 0 else lo / cpu,
        sw_max=math.inf if lo == hi == 0 else hi / cpu,
        tracks=WarningTracks(*(value(0x2500, i) for i in (1, 2, 3, 4)))
        if profile.warning_tracks else None,
        standstill_velocity=value(0x2610) / cpu,
        stop_timeout_us=value(0x2611) * 1000,
        halt_option=value(0x605D),
        interpolation_period_us=max(1, round(period_value * 10.0 ** period_index * 1e6)),
        segment_capacity=value(0x2000),
    )
    g = drive.servo.gains
    g.kp, g.kd, g.ki, g.integral_limit = (value(0x2400, i) for i in (1, 2, 3, 4))
    drive.brake.release_delay_us = value(0x2600, 1) * 1000
    drive.brake.engage_delay_us = value(0x2600, 2) * 1000
    drive.sm.options = OptionCodes(quick_stop=value(0x605A), shutdown=value(0x605B),
                                   disable_operation=value(0x605C),
                                   fault_reaction=value(0x605E))
    # the set points from their objects: after a reset node they hold the stored or EDS
    # value, not 0, and they scale with the parameters
    drive.set_target_position(value(0x607A) / cpu)
    drive.target_torque = value(0x6071) / 1000.0 * rated
    drive.torque_offset = value(0x60B2) / 1000.0 * rated
