"""pytest plugin for mutation runs (loaded by ``bench/mutation.py`` in its scratch copy only):
run a mutant's tests fastest first, by the durations mutmut measured, so that with ``-x`` a
killed mutant costs its cheapest failing test instead of whatever the file order put first.
Survivors cost the same either way; on this project's firmware most mutants die, and the
slow tests (whole-rack runs) come last.
"""

from __future__ import annotations

import json
from pathlib import Path

_STATS = Path("mutmut-stats.json")


def pytest_collection_modifyitems(session, config, items) -> None:
    """Sort by measured duration; tests mutmut never timed keep their place at the end."""
    if not _STATS.is_file():
        return
    durations = json.loads(_STATS.read_text()).get("duration_by_test", {})
    unknown = float("inf")
    items.sort(key=lambda item: durations.get(item.nodeid, unknown))
