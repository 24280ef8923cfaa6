"""Where a run's files go: ``runs/<program>-<timestamp>/`` by default (``--out`` chooses),
holding ``candump.log`` (exactly ``candump -L``; virtual timestamps in virtual time),
``summary.json``, ``summary.txt`` and the plots (docs/run-folder.md)."""

from __future__ import annotations

import time
from pathlib import Path

LOG_NAME = "candump.log"


def make(out: Path | None, program: Path, root: Path = Path("runs")) -> Path:
    """The folder for this run, created (a new name if one of that second exists)."""
    if out is None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        out = root / f"{program.stem}-{stamp}"
        n = 1
        while out.exists():
            n += 1
            out = root / f"{program.stem}-{stamp}-{n}"
    out.mkdir(parents=True, exist_ok=True)
    return out
