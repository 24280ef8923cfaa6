"""MuJoCo's profiling timers, kept off the system clock where reading it is a system call.

MuJoCo reads the clock about 34 times per ``mj_step`` (and per ``mj_forward``) for the
``mjData.timer`` diagnostics. Natively that is the vDSO's ``clock_gettime`` (nanoseconds). Under
User-Mode Linux, where the vcan tier runs, there is no vDSO: each read is a real system call of
60-90 us, so one 20 us step costs 1.6-3.5 ms (measured: 1615 us against 18 us). There MuJoCo gets
its timer callback (``mjcb_time``) from C: libc's ``drand48``, which takes no argument, returns a
double and makes no system call. A Python callable would do too but costs twice the step itself
(35 us a step). Neither the host nor the rack reads ``mjData.timer``; with the callback set its
durations are noise. Where the clock is cheap nothing changes.
"""

from __future__ import annotations

import ctypes
import time

import mujoco

_installed: list[object] = []  # keeps the ctypes function alive for as long as MuJoCo holds it


def clock_reads_are_slow(samples: int = 200, limit_s: float = 2e-6) -> bool:
    """Does reading the monotonic clock cost more than ``limit_s`` (a system call, no vDSO)?"""
    t0 = time.perf_counter()
    for _ in range(samples):
        time.monotonic()
    return (time.perf_counter() - t0) / samples > limit_s


def quiet_timers_where_clocks_are_slow() -> bool:
    """Give MuJoCo a clock that costs nothing where the real one is slow; idempotent. True if
    the callback is (now) set."""
    if _installed:
        return True
    if not clock_reads_are_slow():
        return False
    try:
        fn = ctypes.CDLL(None).drand48
        fn.restype, fn.argtypes = ctypes.c_double, []
    except (OSError, AttributeError):  # no C library to borrow from: a Python callable
        fn = lambda: 0.0  # noqa: E731
    mujoco.set_mjcb_time(fn)
    _installed.append(fn)
    return True
