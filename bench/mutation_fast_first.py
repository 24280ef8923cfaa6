"""pytest plugin for mutation runs (loaded by ``bench/mutation.py`` in its scratch copy only).

* It narrows the collection to the test files the target names (``mutation_selection.json``,
  globs; a pattern starting with ``!`` leaves out the tests whose node id it matches): mutmut
  is configured with all of ``tests/``, so adding a test file does not change
  mutmut's configuration (which would make it throw away every verdict).
* It makes hypothesis deterministic (derandomized, no example database), so a verdict does
  not depend on which examples a run happened to draw.
* It runs no test for a mutant ``mutation_equivalent.txt`` lists (exit 5, "no tests"): it is
  left out of the score anyway, and a survivor costs every test it reaches.
* It runs a mutant's tests fastest first, by the durations mutmut measured, so that with
  ``-x`` a killed mutant costs its cheapest failing test instead of whatever the file order
  put first. Survivors cost the same either way; most mutants die, and the slow tests
  (whole-rack runs) come last.
"""

from __future__ import annotations

import fnmatch
import json
import os
from pathlib import Path

_STATS = Path("mutmut-stats.json")
_SELECTION = Path("mutation_selection.json")
_EQUIVALENT = Path("mutation_equivalent.txt")  # copied beside it by bench/mutation.py


def _listed_equivalent(mutant: str) -> bool:
    if not mutant or not _EQUIVALENT.is_file():
        return False
    return any(line.split(" -- ")[0].strip() == mutant
               for line in _EQUIVALENT.read_text().splitlines() if not line.startswith("#"))


def pytest_configure(config) -> None:
    """Hypothesis tests draw the same examples in every run of every mutant (by default each
    run draws new ones, so a mutant a random example happened to catch once would be "killed"
    in one run and "survive" the next)."""
    try:
        from hypothesis import settings
    except ImportError:
        return
    settings.register_profile("mutation", derandomize=True, database=None)
    settings.load_profile("mutation")


def pytest_collection_modifyitems(session, config, items) -> None:
    if _listed_equivalent(os.environ.get("MUTANT_UNDER_TEST", "")):
        config.hook.pytest_deselected(items=list(items))
        items[:] = []
        return
    if _SELECTION.is_file():
        patterns = json.loads(_SELECTION.read_text())
        files = [p for p in patterns if not p.startswith("!")]
        left_out = [p[1:] for p in patterns if p.startswith("!")]
        keep = [i for i in items
                if any(fnmatch.fnmatch(i.nodeid.split("::")[0], p) for p in files)
                and not any(fnmatch.fnmatch(i.nodeid, p) for p in left_out)]
        config.hook.pytest_deselected(items=[i for i in items if i not in keep])
        items[:] = keep
    if _STATS.is_file():
        durations = json.loads(_STATS.read_text()).get("duration_by_test", {})
        unknown = float("inf")  # tests mutmut never timed keep their place, at the end
        items.sort(key=lambda item: durations.get(item.nodeid, unknown))
