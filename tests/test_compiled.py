"""The compiled build's guard (hal_hil/compiled.py): a build runs only while every source it
was made from is unchanged, HAL_HIL_PURE=1 runs the sources, and a build CI asked for is the one
that runs (HAL_HIL_EXPECT_COMPILED=1, set by .ci/run for its compiled pass)."""

from __future__ import annotations

import importlib.machinery
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hal_hil import compiled
from hal_hil.compiled import Decision, SourceFinder, decide, module_name, source_digest


def _tree(tmp_path: Path, sources: dict[str, str]) -> Path:
    """A project root with the given sources and a manifest of their digests."""
    for rel, text in sources.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    manifest = tmp_path / "firmware_model" / "native.json"
    manifest.write_text(json.dumps({"compiler": "mypyc", "sources": {
        rel: source_digest(tmp_path / rel) for rel in sources}}))
    return manifest


SOURCES = {"firmware_model/drive.py": "X = 1\n", "firmware_model/modes/__init__.py": "",
           "sim_bridge/wire.py": "Y = 2\n"}


def test_an_unchanged_build_runs_compiled(tmp_path):
    d = decide(_tree(tmp_path, SOURCES), environ={})
    assert d.compiled and not d.why
    assert set(d.modules) == {"firmware_model.drive", "firmware_model.modes", "sim_bridge.wire"}


def test_one_changed_source_sends_the_whole_group_to_its_sources_and_names_it(tmp_path):
    manifest = _tree(tmp_path, SOURCES)
    (tmp_path / "sim_bridge" / "wire.py").write_text("Y = 3\n")
    d = decide(manifest, environ={})
    assert not d.compiled
    assert "sim_bridge/wire.py changed since it was compiled" in d.why
    assert len(d.modules) == 3  # every module of the group, not only the changed one


def test_a_removed_source_counts_as_changed(tmp_path):
    manifest = _tree(tmp_path, SOURCES)
    (tmp_path / "firmware_model" / "drive.py").unlink()
    assert not decide(manifest, environ={}).compiled


def test_hal_hil_pure_runs_the_sources_without_a_warning(tmp_path):
    d = decide(_tree(tmp_path, SOURCES), environ={"HAL_HIL_PURE": "1"})
    assert not d.compiled and not d.why and len(d.modules) == 3


def test_built_modules_without_a_manifest_run_nothing_of_theirs_and_say_so(tmp_path):
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    lib = tmp_path / "firmware_model" / ("native__mypyc" + suffix)
    lib.parent.mkdir(parents=True)
    lib.write_bytes(b"")
    d = decide(tmp_path / "firmware_model" / "native.json", environ={})
    assert not d.compiled and "without native.json" in d.why
    assert decide(tmp_path / "nothing" / "native.json", environ={}) == Decision(False)


def test_module_names_of_sources():
    assert module_name("firmware_model/modes/__init__.py") == "firmware_model.modes"
    assert module_name("hal_hil/run/recorder.py") == "hal_hil.run.recorder"


def test_the_source_finder_imports_the_py_file_of_a_listed_module_only(tmp_path):
    src = tmp_path / "pkg_x" / "mod.py"
    src.parent.mkdir()
    src.write_text("WHERE = 'source'\n")
    (tmp_path / "pkg_x" / "__init__.py").write_text("")
    finder = SourceFinder({"pkg_x.mod": src, "pkg_x": tmp_path / "pkg_x" / "__init__.py"})
    spec = finder.find_spec("pkg_x.mod")
    assert isinstance(spec.loader, importlib.machinery.SourceFileLoader)
    assert spec.origin == str(src)
    assert finder.find_spec("pkg_x").submodule_search_locations == [str(src.parent)]
    assert finder.find_spec("pkg_y.other") is None


def test_a_process_runs_what_the_guard_decided():
    """In a fresh process: with HAL_HIL_PURE=1 every module of the group is its source."""
    code = ("import firmware_model.drive, sim_bridge.wire; "
            "from hal_hil.compiled import running_compiled, guard; "
            "print(guard().compiled, running_compiled())")
    env = {**os.environ, "HAL_HIL_PURE": "1"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.split(None, 1)
    assert out == ["False", "[]\n"]


@pytest.mark.skipif(os.environ.get("HAL_HIL_EXPECT_COMPILED") != "1",
                    reason="the compiled pass of .ci/run sets HAL_HIL_EXPECT_COMPILED=1")
def test_the_build_ci_made_is_the_one_that_runs():
    import firmware_model.drive
    import hal_hil.master
    import sim_bridge.wire

    decision = compiled.guard()
    assert decision.compiled, decision.why
    for module in (firmware_model.drive, sim_bridge.wire, hal_hil.master):
        assert module.__file__.endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES))
