"""What the soak benchmarks (``bench/soak.py``, ``bench/soak_vcan.py``) share: frame kinds,
candump log reading, SYNC jitter, per-thousand figures, and a process's CPU and memory from
``/proc``. Pure helpers: no bus, no simulation.

Frame kinds (the CANopen predefined connection set, CiA 301 7.3.5, plus the soak's own foreign
identifier): NMT 0x000, SYNC 0x080, EMCY 0x081-0x0FF, TPDO 0x180/0x280/0x380/0x480 + node,
RPDO 0x200/0x300/0x400/0x500 + node, SDO 0x580/0x600 + node, heartbeat 0x700 + node (the
master's 0x77F included), foreign (the background sender's identifier, 0x7E0 by default),
error (error frames), other (anything else: a soak that accounts for every frame has none).
"""

from __future__ import annotations

import bisect
import itertools
import math
import os
from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path

FOREIGN_ID = 0x7E0
KINDS = ("NMT", "SYNC", "EMCY", "TPDO", "RPDO", "SDO", "heartbeat", "foreign", "error", "other")


def kind_of(can_id: int, foreign: int = FOREIGN_ID, error: bool = False) -> str:
    """The kind of a standard frame's identifier (module docstring)."""
    if error:
        return "error"
    if can_id == foreign:
        return "foreign"
    if can_id == 0x000:
        return "NMT"
    if can_id == 0x080:
        return "SYNC"
    fn, node = can_id & 0x780, can_id & 0x7F
    if node == 0 or can_id > 0x7FF:
        return "other"
    return {0x080: "EMCY", 0x180: "TPDO", 0x280: "TPDO", 0x380: "TPDO", 0x480: "TPDO",
            0x200: "RPDO", 0x300: "RPDO", 0x400: "RPDO", 0x500: "RPDO",
            0x580: "SDO", 0x600: "SDO", 0x700: "heartbeat"}.get(fn, "other")


def read_candump(path: str | Path) -> Iterator[tuple[int, int, str]]:
    """``(t_us, can_id, data_hex)`` for each line of a ``candump -L`` log (an error frame's
    8-digit identifier keeps its CAN_ERR_FLAG bit, 0x20000000)."""
    with Path(path).open() as f:
        for line in f:
            stamp, _chan, frame = line.split(" ", 2)
            sec, usec = stamp[1:-1].split(".")
            ident, _, data = frame.rstrip("\n").partition("#")
            yield int(sec) * 1_000_000 + int(usec), int(ident, 16), data


def count_kinds(ids: Sequence[int] | Iterator[int], foreign: int = FOREIGN_ID) -> dict[str, int]:
    c: Counter[str] = Counter()
    for i in ids:
        c[kind_of(i & 0x1FFFFFFF, foreign, error=bool(i & 0x20000000))] += 1
    return {k: c.get(k, 0) for k in KINDS}


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q``-th percentile (0-100) by the nearest-rank method (a value that occurred)."""
    if not values:
        return math.nan
    s = sorted(values)
    return s[max(0, math.ceil(q / 100 * len(s)) - 1)]


def sync_jitter(times_us: Sequence[int], period_us: int) -> dict:
    """SYNC period error from the frames' own timestamps: |interval - period| over
    consecutive SYNCs, p99 and max, in microseconds; also the intervals' extremes."""
    d = [b - a for a, b in itertools.pairwise(times_us)]
    if not d:
        return {"syncs": len(times_us)}
    err = [abs(x - period_us) for x in d]
    return {"syncs": len(times_us), "period_us": period_us,
            "mean_interval_us": round(sum(d) / len(d), 2),
            "min_interval_us": min(d), "max_interval_us": max(d),
            "jitter_p99_us": percentile(err, 99), "jitter_max_us": max(err),
            "intervals_over_1_5_periods": sum(1 for x in d if x > 1.5 * period_us)}


def per_thousand(part: int, whole: int) -> float:
    return round(1000.0 * part / whole, 4) if whole else 0.0


def nearest(sorted_us: Sequence[int], t: int, tol_us: int = 2) -> int | None:
    """Index of the value within ``tol_us`` of ``t`` in a sorted list, else None (the same
    frame stamped by candump and by python-can may differ by a microsecond of rounding)."""
    i = bisect.bisect_left(sorted_us, t - tol_us)
    if i < len(sorted_us) and abs(sorted_us[i] - t) <= tol_us:
        return i
    return None


# ---- a process's CPU and memory ------------------------------------------------------------

_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def proc_sample(pid: int | str = "self") -> tuple[float, int] | None:
    """(CPU seconds user + system, RSS KiB) of a live process from /proc, else None."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            stat = f.read()
        with open(f"/proc/{pid}/status") as f:
            status = f.read()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / _TICK  # utime, stime (fields 14, 15)
    rss = 0
    for line in status.splitlines():
        if line.startswith("VmRSS:"):
            rss = int(line.split()[1])
            break
    return cpu, rss


def machine_cpu() -> tuple[float, float] | None:
    """(busy, total) seconds of all CPUs since boot, from /proc/stat."""
    try:
        with open("/proc/stat") as f:
            parts = f.readline().split()[1:]
    except OSError:
        return None
    v = [int(x) / _TICK for x in parts]
    idle = v[3] + (v[4] if len(v) > 4 else 0.0)
    return sum(v) - idle, sum(v)


def rss_summary(samples_kib: Sequence[int]) -> dict:
    if not samples_kib:
        return {}
    first, last = samples_kib[0], samples_kib[-1]
    return {"samples": len(samples_kib), "first_mib": round(first / 1024, 2),
            "last_mib": round(last / 1024, 2), "max_mib": round(max(samples_kib) / 1024, 2),
            "growth_mib": round((last - first) / 1024, 2)}
