#!/usr/bin/env python3
"""Compile the drive firmware, the rack and the wire with mypyc, in place, from the same source.

    python tools/compile.py                # build (about a minute); needs mypy and a C compiler
    python tools/compile.py --if-possible  # the same, but without mypy or a compiler: exit 0
    python tools/compile.py --clean        # remove every built module and the manifest

The modules are those ``[tool.hal-hil] compiled`` in pyproject.toml lists (globs, relative to the
project). Each becomes an extension module beside its ``.py`` file, all in one mypyc group whose
shared library is ``firmware_model/native__mypyc``; ``firmware_model/native.json`` records the
SHA-256 of every source compiled. At import, ``hal_hil.compiled.guard`` runs the built modules
only while every source still has its recorded digest; otherwise (or with ``HAL_HIL_PURE=1``)
the whole group runs from source. Without mypy or a compiler this exits 2 (0 with
``--if-possible``) and the project runs as plain Python, unchanged; a failed build exits 2 and
leaves no built module behind.
"""

from __future__ import annotations

import argparse
import importlib.machinery
import json
import os
import shutil
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ["HAL_HIL_PURE"] = "1"  # (this tool's own imports: no word about the build it replaces)
from hal_hil.compiled import GROUP_LIBRARY, MANIFEST, PACKAGES, source_digest  # noqa: E402


class _UnavailableError(Exception):
    """No mypyc or no C compiler here: the project runs as plain Python."""


def listed_sources() -> list[str]:
    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["hal-hil"]["compiled"]
    out: set[str] = set()
    for pattern in globs:
        found = sorted(str(p.relative_to(ROOT)) for p in ROOT.glob(pattern))
        if not found:
            raise ValueError(f"compile: {pattern!r} (pyproject [tool.hal-hil] compiled) "
                             "matches no file")
        out.update(found)
    return sorted(out)


def clean() -> int:
    suffixes = tuple(importlib.machinery.EXTENSION_SUFFIXES)
    removed = 0
    for pkg in PACKAGES:
        for p in (ROOT / pkg).rglob("*"):
            if p.is_file() and p.name.endswith(suffixes):
                p.unlink()
                removed += 1
    MANIFEST.unlink(missing_ok=True)
    return removed


def build(sources: list[str], jobs: int) -> None:
    try:
        from mypyc.build import mypycify
        from setuptools import setup
    except ImportError as exc:
        raise _UnavailableError(f"compile: {exc.name} is not installed (pip install -e "
                                "'.[compile]'); the project runs as plain Python") from None
    if shutil.which(os.environ.get("CC", "cc")) is None:
        raise _UnavailableError("compile: no C compiler (cc); the project runs as plain "
                                "Python")
    digests = {rel: source_digest(ROOT / rel) for rel in sources}  # as compiled, not as after
    with tempfile.TemporaryDirectory(prefix="hal-hil-mypyc-") as tmp:
        os.chdir(ROOT)
        extensions = mypycify(["--follow-imports=silent", "--ignore-missing-imports", *sources],
                              group_name=f"firmware_model.{GROUP_LIBRARY.split('__')[0]}",
                              opt_level="3")
        setup(name="hal-hil-compiled", ext_modules=extensions,
              script_args=["-q", "build_ext", "--inplace", f"-j{jobs}", "--build-temp", tmp])
    MANIFEST.write_text(json.dumps({"compiler": "mypyc", "sources": digests}, indent=1) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clean", action="store_true", help="remove built modules and the manifest")
    ap.add_argument("--if-possible", action="store_true",
                    help="without mypy or a C compiler, say so and exit 0 (plain Python)")
    ap.add_argument("-j", "--jobs", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    removed = clean()
    if args.clean:
        print(f"compile: removed {removed} built modules")
        return
    try:
        sources = listed_sources()
    except ValueError as exc:
        print(exc, file=sys.stderr)
        raise SystemExit(2) from None
    try:
        build(sources, args.jobs)
    except _UnavailableError as exc:
        print(exc, file=sys.stderr)
        raise SystemExit(0 if args.if_possible else 2) from None
    except SystemExit:  # (mypyc exits 1 after printing its type errors)
        clean()
        print("compile: failed (above); the project runs as plain Python", file=sys.stderr)
        raise SystemExit(2) from None
    print(f"compile: {len(sources)} modules built ({MANIFEST.relative_to(ROOT)})")


if __name__ == "__main__":
    main()
