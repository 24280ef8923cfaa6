"""The swing-time set point of the 1974 runtime (warning tracks that keep a joint off its limits).

One piece of pure maths serves both sides of the bus: the drive's servo applies it here, the host
applies it to the CSP targets it streams to a drive without warning tracks. It lives in
``hal_hil.swing_time`` (the formula, its derivation and its floating-point guarantees); this is
the only thing the drive model takes from the host package.
"""

from hal_hil.swing_time import WarningTrackError, WarningTracks, swing_time_set_point

__all__ = ["WarningTrackError", "WarningTracks", "swing_time_set_point"]
