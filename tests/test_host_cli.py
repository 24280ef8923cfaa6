"""hal-hil, the host's main job, on the embedded default."""

from pathlib import Path

import can

from hal_hil.cli import main


def test_hal_hil_moves_the_embedded_arm_in_both_modes(tmp_path: Path, capsys):
    assert main(["--duration", "0.5"]) == 0
    log = tmp_path / "run.log"
    assert main(["--mode", "segments", "--duration", "0.5", "--candump", str(log)]) == 0
    out = capsys.readouterr().out
    assert out.count("STARTED|TERMINATED") == 12
    assert len(list(can.CanutilsLogReader(str(log)))) > 500


def test_bad_input_is_one_line_and_exit_2(capsys):
    assert main(["--config", "/nonexistent.yaml"]) == 2
    assert main(["--duration", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and err[0].startswith("hal-hil: /nonexistent.yaml")
