"""hal-hil, the host's main job, on the embedded default: programs run, bad input refused."""

from pathlib import Path

import can
import pytest

from hal_hil.cli import main
from hal_hil.embedded import CONFIGS

PROGRAMS = CONFIGS / "programs"


def test_hal_hil_alone_runs_the_bundled_example(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "running" in out and "via_then.al" in out
    assert out.count("STARTED|TERMINATED") == 6
    assert "THEN of via 1 of MOVE ARM" in out and "both vias reached" in out


def test_run_a_program_in_segment_mode_with_a_candump(tmp_path: Path, capsys):
    log = tmp_path / "run.log"
    assert main(["run", str(PROGRAMS / "two_groups.al"), "--mode", "segments",
                 "--candump", str(log)]) == 0
    out = capsys.readouterr().out
    assert "wrist saw upper_done" in out and out.rstrip().endswith("done")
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
    assert main(["--config", "/nonexistent.yaml"]) == 2
    assert main(["run", "/nonexistent.al"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and err[0].startswith("hal-hil: /nonexistent.yaml")
    assert err[1].startswith("hal-hil: cannot read /nonexistent.al")
