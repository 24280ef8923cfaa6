"""Benchmark of ``hal-hil decode``: decode throughput against python-can's reader alone.

The log is what the embedded system writes (``hal-hil --candump``, the bundled example in
virtual time, once in CSP and once in segment-table mode: boot-up, SDO configuration, block
transfers, SYNC, PDOs, state changes), repeated until it has ``--lines`` lines. In one run,
alternating, it measures

* ``reader``: ``can.CanutilsLogReader`` over the file, every message taken (what decoding is
  built on, and the bound it cannot beat);
* ``decode``: :func:`hal_hil.decode.decode_file` over the same file, every event (with its text
  and fields) taken: reader, bad-line check, SDO reassembly, PDO decoding, state tracking;
* ``cli_text``: ``hal-hil decode LOG`` as a person runs it, text written to /dev/null.

Each figure is the best of ``--repeat`` runs (the least disturbed by other load), in frames
(lines) per second; the ratio decode / reader is the target (at least 0.5).

Run:  python bench/bench_decode.py [--lines 300000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

import can

from hal_hil.cli import main as hal_hil_main
from hal_hil.decode import decode_file
from hal_hil.decode.cli import main as decode_main

TARGET_RATIO = 0.5
PROGRAM = Path(__file__).resolve().parent.parent / "configs" / "programs" / "via_then.al"


def make_log(directory: Path, lines: int) -> Path:
    parts = []
    for mode in ("csp", "segments"):
        part = directory / f"{mode}.log"
        with contextlib.redirect_stdout(io.StringIO()):
            status = hal_hil_main(["run", str(PROGRAM), "--mode", mode,
                                   "--candump", str(part)])
        if status != 0:
            raise SystemExit(f"hal-hil run --mode {mode} exited {status}")
        parts.append(part.read_text())
    one = "".join(parts)
    n = one.count("\n")
    log = directory / "bench.log"
    log.write_text(one * -(-lines // n))
    return log


def reader_run(log: Path) -> tuple[float, int]:
    t0 = time.perf_counter()
    n = 0
    with can.CanutilsLogReader(str(log)) as reader:
        for _ in reader:
            n += 1
    return time.perf_counter() - t0, n


def decode_run(log: Path) -> tuple[float, int]:
    t0 = time.perf_counter()
    n = 0
    for _ in decode_file(log):
        n += 1
    return time.perf_counter() - t0, n


def cli_run(log: Path) -> tuple[float, int]:
    with open(os.devnull, "w") as null, contextlib.redirect_stdout(null):
        t0 = time.perf_counter()
        status = decode_main([str(log)])
        wall = time.perf_counter() - t0
    return wall, status


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=300_000, help="log lines (at least)")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        log = make_log(Path(tmp), args.lines)
        lines = log.read_text().count("\n")
        runs: dict[str, list[float]] = {"reader": [], "decode": [], "cli_text": []}
        frames = events = 0
        for _ in range(args.repeat):
            wall, frames = reader_run(log)
            runs["reader"].append(wall)
            wall, events = decode_run(log)
            runs["decode"].append(wall)
            wall, status = cli_run(log)
            if status != 0:
                raise SystemExit(f"hal-hil decode exited {status}")
            runs["cli_text"].append(wall)
    best = {k: frames / min(v) for k, v in runs.items()}
    median = {k: frames / statistics.median(v) for k, v in runs.items()}
    ratio = best["decode"] / best["reader"]
    out = {
        "benchmark": "hal-hil decode vs python-can CanutilsLogReader, same candump -L log",
        "log": "hal-hil --candump of via_then.al (csp + segments), repeated",
        "lines": lines, "frames": frames, "events": events, "repeat": args.repeat,
        "reader_frames_per_s": round(best["reader"]),
        "decode_frames_per_s": round(best["decode"]),
        "cli_text_frames_per_s": round(best["cli_text"]),
        "ratio_decode_to_reader": round(ratio, 3),
        "ratio_cli_text_to_reader": round(best["cli_text"] / best["reader"], 3),
        "ratio_decode_to_reader_median": round(median["decode"] / median["reader"], 3),
        "target_ratio": TARGET_RATIO,
        "meets_target": ratio >= TARGET_RATIO,
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
