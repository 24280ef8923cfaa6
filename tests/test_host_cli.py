"""hal-hil, the host's main job, on the embedded default: programs run, bad input refused."""

import json
from pathlib import Path

import can
import pytest

from hal_hil.cli import main
from hal_hil.embedded import CONFIGS

PROGRAMS = CONFIGS / "programs"


def test_hal_hil_alone_runs_the_bundled_example_into_a_run_folder(tmp_path, capsys,
                                                                   monkeypatch):
    monkeypatch.chdir(tmp_path)  # the default folder is runs/<program>-<timestamp>/
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "running" in out and "via_then.al" in out
    assert out.count("STARTED|TERMINATED") == 6
    assert "THEN of via 1 of MOVE ARM" in out and "both vias reached" in out
    (folder,) = (tmp_path / "runs").iterdir()
    assert folder.name.startswith("via_then-")
    names = {p.name for p in folder.iterdir()}
    assert names == {"candump.log", "summary.json", "summary.txt", "position.png",
                     "tracking.png", "bus_load.png"}
    assert all((folder / n).stat().st_size > 10_000 for n in names if n.endswith(".png"))
    msgs = list(can.CanutilsLogReader(str(folder / "candump.log")))
    assert len(msgs) > 1000 and msgs[0].timestamp < 0.01  # virtual time from 0
    s = json.loads((folder / "summary.json").read_text())
    assert s["exit_status"] == 0 and s["failures"] == []
    (move,) = s["moves"]
    assert move["group"] == "ARM" and set(move["status"].values()) == {"STARTED|TERMINATED"}
    assert list(move["then"]) == ["1", "2"]
    assert s["tracking_error"]["j1_waist"]["max"] < 1e-3
    assert 0.05 < s["bus"]["mean_load"] < 0.5 and s["bus"]["frames"] == len(msgs)
    assert s["emcy"] == [] and s["real_time_factor"] > 0
    text = (folder / "summary.txt").read_text()
    assert text.startswith("program ") and "THEN 1 at" in text


def test_run_a_program_in_segment_mode_with_a_candump(tmp_path: Path, capsys):
    log = tmp_path / "run.log"
    assert main(["run", str(PROGRAMS / "two_groups.al"), "--mode", "segments",
                 "--candump", str(log), "--out", str(tmp_path / "run"), "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "wrist saw upper_done" in out and "\ndone\n" in out
    assert "] monitor boom_guard never fired (" in out.split("\ndone\n")[1]  # said at the end
    assert out.count("STARTED|TERMINATED") == 15  # upper 3, wrist 3 + 3, ARM 6
    assert len(list(can.CanutilsLogReader(str(log)))) > 500


@pytest.mark.parametrize(("program", "reason"), [
    ("MOVE ARM TO (1 deg) WITH DURATION = 1 s;\n",
     "bad.al:1:13: "),
    ("PRINT 1;\nMOVE j3_boom TO (30 deg) WITH DURATION = 1 s;\n", "bad.al:2:"),
    ("MOVE j2_shoulder TO (0.1 rad);\n", "bad.al:1:"),
    ("PRINT 1\nPRINT 2;\n", "bad.al:2:1: "),
])
def test_a_malformed_program_is_one_line_and_exit_2_before_anything_moves(
        tmp_path, capsys, program, reason):
    (tmp_path / "bad.al").write_text(program)
    log = tmp_path / "run.log"
    assert main(["run", str(tmp_path / "bad.al"), "--candump", str(log)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"hal-hil: {tmp_path}/{reason}"), err
    assert not log.exists() or log.read_text() == ""  # refused before the bus was opened


def test_bad_input_is_one_line_and_exit_2(capsys):
    assert main(["--config", "/nonexistent.yaml"]) == 2  # (refused: no run folder is made)
    assert main(["run", "/nonexistent.al"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and err[0].startswith("hal-hil: /nonexistent.yaml")
    assert err[1].startswith("hal-hil: cannot read /nonexistent.al")
