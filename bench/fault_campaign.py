"""The fault campaign (issue 10, scope 1): every fault of sim_bridge.fault_campaign on a move in
CSP and in segment mode, in virtual time; prints JSON (one object per row) and, with
``--markdown``, the README's table.

Run:  python bench/fault_campaign.py [--markdown] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim_bridge.fault_campaign import FAULTS, run_case

MODES = ("csp", "segments")


def cell(r: dict) -> str:
    """One mode's result in a table cell."""
    what = "completed" if r["outcome"] == "completed" else (r["cause"] or "no host") \
        .replace("|", "/")
    parts = [what]
    if r["outcome"] != "completed":
        parts.append(f"host {r['detected_periods']}" if r["detected_periods"] is not None
                     else "host -")
    parts.append(f"braked {r['braked_periods']}")
    return "; ".join(parts)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--markdown", action="store_true", help="print the README's table too")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    logging.disable(logging.WARNING)  # the host's warnings are the campaign's subject, not news
    rows = []
    t0 = time.perf_counter()
    for fault in FAULTS:
        by_mode = {}
        for mode in MODES:
            t = time.perf_counter()
            r = run_case(fault, mode, seed=args.seed).row()
            r["wall_s"] = round(time.perf_counter() - t, 2)
            print(json.dumps(r), flush=True)
            by_mode[mode] = r
        rows.append((fault, by_mode))
    print(json.dumps({"rows": len(rows) * len(MODES),
                      "wall_s": round(time.perf_counter() - t0, 1),
                      "fallen": sum(r["max_drift_braked"] >= 0.002 for _, m in rows
                                    for r in m.values()),
                      "brake_open": sum(not r["brakes_closed"] for _, m in rows
                                        for r in m.values()),
                      "host_errors": sum(r["host_error"] is not None for _, m in rows
                                         for r in m.values())}))
    if args.markdown:
        print("\n| fault | CSP | segment mode | worst drift braked | faulted joint moved |")
        print("| --- | --- | --- | --- | --- |")
        for fault, m in rows:
            drift = max(r["max_drift_braked"] for r in m.values())
            moved = m["csp"]["faulted_joint_travel"]
            print(f"| {fault.what} | {cell(m['csp'])} | {cell(m['segments'])} | "
                  f"{drift * 1000:.2f} mrad | "
                  f"{'-' if moved is None else f'{moved * 1000:.1f} mrad'} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
