"""``hal-hil decode LOG``: a CANopen-aware reading of a candump -L log.

    hal-hil decode run.log
    hal-hil decode run.log --rack configs/stanford_arm_mixed.yaml --kind emcy --kind state
    hal-hil decode capture.log --eds 5=vendor.eds --node 5 --json

One line per event for a person (log line, ``(timestamp)``, COB-ID, text), or with ``--json``
one JSON object per event for a program. Exit status: 0 every line decoded; 1 some lines were not
candump format (each reported on stderr as ``LOG:LINE: not candump format: ...``, the rest
decoded); 2 the log cannot be read, or a bad option, config or EDS (one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import TextIO

from hal_hil.cli_args import ArgumentParser
from hal_hil.decode import KINDS, Decoder, EdsError, Event, decode_file, eds_map

EXIT_OK, EXIT_BAD_LINES, EXIT_UNREADABLE = 0, 1, 2
SHOWN = 120  # characters of a bad line quoted on stderr


def _node(text: str) -> int:
    try:
        n = int(text, 0)
    except ValueError:
        n = -1
    if not 0 <= n <= 127:
        raise argparse.ArgumentTypeError(f"must be a node id 0..127, got {text!r}")
    return n


def _kinds(text: str) -> list[str]:
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds:
        raise argparse.ArgumentTypeError(f"must be one of {', '.join(KINDS)}, got {text!r}")
    return kinds


def parse(argv: list[str] | None) -> argparse.Namespace:
    ap = ArgumentParser(
        prog="hal-hil decode", description=__doc__.splitlines()[0].replace("``", ""),
        epilog="EDS per node: --eds NODE=FILE, else the --rack or --config joint's, else "
               "--eds FILE, else configs/servo_drive.eds. Node filter: an NMT command to all "
               "nodes (node 0) matches any --node.")
    ap.add_argument("log", type=Path, help="candump -L log ('-': standard input; .gz: gzip)")
    ap.add_argument("--config", type=Path, metavar="ROBOT_YAML",
                    help="hal-hil robot config: each joint's node_id and eds")
    ap.add_argument("--rack", type=Path, metavar="RACK_YAML",
                    help="rack config: each joint's node_id and profile (full: "
                         "servo_drive.eds, plain: plain_drive.eds)")
    ap.add_argument("--eds", action="append", default=[], metavar="NODE=FILE",
                    help="EDS of one node; FILE alone: of every node without one "
                         "(repeatable)")
    ap.add_argument("--json", action="store_true", help="one JSON object per event")
    ap.add_argument("--node", action="append", type=_node, default=[], metavar="N",
                    help="only events about node N (repeatable)")
    ap.add_argument("--kind", action="append", type=_kinds, default=[], metavar="KIND",
                    help=f"only events of this kind: {', '.join(KINDS)} (repeatable, or "
                         "comma-separated)")
    return ap.parse_args(argv)


def _text(ev: Event) -> str:
    cid = "" if ev.can_id is None else f"{ev.can_id:03X}"
    return f"{ev.line:>6} ({ev.timestamp:.6f}) {cid:>3}  {ev.text}\n"


def _json(ev: Event) -> str:
    return json.dumps(ev.as_dict(), separators=(",", ":")) + "\n"


def run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    try:
        nodes, default = eds_map(args.config, args.rack, args.eds)
        decoder = Decoder(nodes, default)
    except EdsError as exc:
        return _refuse(err, str(exc))
    try:
        events = decode_file(args.log, decoder)
    except OSError as exc:
        return _refuse(err, f"cannot read {args.log}: {exc.strerror or exc}")
    wanted_nodes = set(args.node)
    wanted_kinds = {k for ks in args.kind for k in ks}
    line = _json if args.json else _text
    write = out.write
    bad = 0
    while True:
        try:
            ev = next(events)
        except StopIteration:
            break
        except OSError as exc:  # reading the log (writing raises out of here)
            return _refuse(err, f"cannot read {args.log}: {exc.strerror or exc}")
        if ev.kind == "bad":
            bad += 1
            shown = ev.fields["line_text"]
            shown = shown if len(shown) <= SHOWN else shown[:SHOWN] + "..."
            err.write(f"{args.log}:{ev.line}: not candump format: {shown}\n")
            if not args.json:
                continue
        if wanted_kinds and ev.kind not in wanted_kinds:
            continue
        if wanted_nodes and ev.node not in wanted_nodes and not (
                ev.kind == "nmt" and ev.node == 0):
            continue
        write(line(ev))
    return EXIT_BAD_LINES if bad else EXIT_OK


def _refuse(err: TextIO, reason: str) -> int:
    err.write(f"hal-hil: {reason}\n")
    return EXIT_UNREADABLE


def main(argv: list[str] | None = None) -> int:
    """``hal-hil decode ...``: ``argv`` are the arguments after ``decode``."""
    args = parse(argv)
    try:
        return run(args, sys.stdout, sys.stderr)
    except BrokenPipeError:  # e.g. piped into head: stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
