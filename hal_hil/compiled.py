"""Which modules run compiled (mypyc), and the guard that never lets a stale one run.

``tools/compile.py`` compiles a list of modules of this project (``[tool.hal-hil] compiled`` in
pyproject.toml: the drive firmware, the rack, the wire) with mypyc, from the same source, into
extension modules next to their ``.py`` files, and writes a manifest (``MANIFEST``) with the
SHA-256 of every source it compiled. Python imports an extension module before a source file of
the same name, so an edited ``.py`` would silently lose to its old build: every package whose
modules may be compiled calls :func:`guard` first thing in its ``__init__``. The guard checks
the whole group against the manifest once per process; if any source differs (or
``HAL_HIL_PURE=1`` is set, or there is no manifest beside built modules) it puts a finder first
on ``sys.meta_path`` that imports every module of the group from its source, and says why in a
warning when that is not what was asked for. All or nothing: compiled code calls compiled code
of its group directly, so a mix of builds would run old code behind new.

Pure Python is always correct; compiled is the same code, faster. The tests run both ways.
"""

from __future__ import annotations

import hashlib
import importlib.abc
import importlib.machinery
import importlib.util
import json
import os
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

from hal_hil.project import ROOT

MANIFEST = ROOT / "firmware_model" / "native.json"  # written by tools/compile.py
PURE_ENV = "HAL_HIL_PURE"  # "1": run every module from its source, even where built
PACKAGES = ("firmware_model", "sim_bridge", "hal_hil")  # whose modules the build may hold


@dataclass
class Decision:
    """What the guard decided for this process: ``compiled`` is True when the built modules
    run; ``why`` says why not (empty when they run, or when nothing was ever built)."""

    compiled: bool
    modules: dict[str, Path] = field(default_factory=dict)  # module -> its source
    why: str = ""


def source_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


GROUP_LIBRARY = "native__mypyc"  # the group's shared library, beside the manifest


def decide(manifest: Path = MANIFEST, environ: dict[str, str] | None = None) -> Decision:
    """Read the manifest and compare every listed source with the digest it was built from."""
    env = os.environ if environ is None else environ
    if not manifest.exists():
        if any(manifest.parent.glob(GROUP_LIBRARY + ".*")):
            return Decision(False, {}, f"compiled modules without {manifest.name}: run "
                                       "python tools/compile.py (or --clean)")
        return Decision(False)  # nothing built: plain Python, nothing to say
    listed: dict[str, str] = json.loads(manifest.read_text())["sources"]
    root = manifest.parent.parent
    modules = {module_name(rel): root / rel for rel in listed}
    if env.get(PURE_ENV) == "1":
        return Decision(False, modules)
    for rel, digest in listed.items():
        src = root / rel
        if not src.exists() or source_digest(src) != digest:
            return Decision(False, modules,
                            f"{rel} changed since it was compiled: running every compiled "
                            "module from source (python tools/compile.py builds them again)")
    return Decision(True, modules)


def module_name(rel: str) -> str:
    """``firmware_model/modes/__init__.py`` -> ``firmware_model.modes``."""
    parts = rel.removesuffix(".py").split("/")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


class SourceFinder(importlib.abc.MetaPathFinder):
    """Imports the listed modules from their ``.py`` files, ahead of any extension module."""

    def __init__(self, modules: dict[str, Path]) -> None:
        self.modules = modules

    def find_spec(self, fullname: str, path: object = None,
                  target: ModuleType | None = None) -> importlib.machinery.ModuleSpec | None:
        src = self.modules.get(fullname)
        if src is None:
            return None
        locations = [str(src.parent)] if src.name == "__init__.py" else None
        return importlib.util.spec_from_file_location(
            fullname, src, submodule_search_locations=locations)


_decision: Decision | None = None


def guard() -> Decision:
    """Decide once per process; before any module of the group is imported, route the group
    to its sources unless the build is current and wanted."""
    global _decision
    if _decision is None:
        _decision = decide()
        if not _decision.compiled and _decision.modules:
            sys.meta_path.insert(0, SourceFinder(_decision.modules))
        if _decision.why:
            warnings.warn(f"hal-hil: {_decision.why}", RuntimeWarning, stacklevel=2)
    return _decision


def running_compiled() -> list[str]:
    """The modules imported so far that run as extension modules (for benchmark reports)."""
    suffixes = tuple(importlib.machinery.EXTENSION_SUFFIXES)
    return sorted(name for name, m in list(sys.modules.items())
                  if name.split(".")[0] in PACKAGES
                  and str(getattr(m, "__file__", "") or "").endswith(suffixes))


def build_name() -> str:
    """Which build this process runs, as benchmarks report it."""
    return "compiled (mypyc)" if guard().compiled else "plain Python"
