"""Where the project's own files are: one place, so that no module computes it from its
``__file__`` (a compiled module's ``__file__`` is not its source's path)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent  # the directory that holds the packages
CONFIGS = ROOT / "configs"  # bundled configs, EDS files, the arm model, example programs
