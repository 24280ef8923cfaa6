"""Fuzz the embedded rack with seeded random frames (issue 10, scope 3) and report JSON: frames
per second, the slowest single frame (wall time, and which), anything that escaped, and
whether an NMT reset node brought every drive back to a state a master can configure.

Run:  python bench/fuzz_rack.py [--frames 1000000] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim_bridge.fuzz import fuzz


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    bar = None
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=args.frames, unit="frame", mininterval=1.0)
    r = fuzz(args.frames, args.seed, progress=(lambda k: bar.update(1)) if bar else None)
    if bar:
        bar.close()
    print(json.dumps({
        "frames": r.frames, "seed": args.seed, "wall_s": round(r.seconds, 2),
        "frames_per_s": round(r.frames_per_s), "bus_s": round(r.bus_s, 2),
        "slowest_frame_ms": round(r.slowest_s * 1e3, 2), "slowest_frame": r.slowest_frame,
        "sdo_requests": r.sdo_requests, "sdo_refused_checked_unchanged": r.sdo_refused,
        "errors": r.errors[:20], "errors_total": len(r.errors),
        "not_recovered_after_reset": r.not_recovered,
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }, indent=2))
    return 1 if r.errors or r.not_recovered else 0


if __name__ == "__main__":
    sys.exit(main())
