"""The main job runs, and in virtual time its candump log is byte-identical run to run and
readable by python-can's candump reader."""

import json
from pathlib import Path

import can
import pytest

from sim_bridge.demo import main


def test_demo_twice_gives_identical_candump_logs(tmp_path: Path, capsys):
    a, b = tmp_path / "a.log", tmp_path / "b.log"
    assert main(["--candump", str(a), "--out", str(tmp_path / "run-a"), "--no-plots"]) == 0
    assert main(["--candump", str(b), "--out", str(tmp_path / "run-b"), "--no-plots"]) == 0
    assert a.read_bytes() == b.read_bytes() == (tmp_path / "run-a" / "candump.log").read_bytes()
    out = capsys.readouterr().out
    assert "TERMINATED" in out and "brake applied" in out
    msgs = list(can.CanutilsLogReader(str(a)))
    assert len(msgs) == len(a.read_text().splitlines()) > 1000
    assert msgs[0].arbitration_id == 0x701 and bytes(msgs[0].data) == b"\x00"
    stamps = [m.timestamp for m in msgs]
    assert stamps == sorted(stamps)


def test_demo_refuses_bad_arguments_with_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--gravity", "nan"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "gravity" in err


def test_arm_demo_moves_six_joints_and_brakes(tmp_path: Path, capsys):
    from sim_bridge.arm_demo import main as arm_main

    log = tmp_path / "arm.log"
    run = tmp_path / "run"
    assert arm_main(["--duration", "1.0", "--candump", str(log), "--out", str(run)]) == 0
    out = capsys.readouterr().out
    assert "6 of 6 brakes applied" in out and "OPERATION_ENABLED" in out
    assert len(list(can.CanutilsLogReader(str(log)))) > 1000
    # the run folder of a job: its log, its summary (its facts, then the bus read back), a plot
    assert log.read_bytes() == (run / "candump.log").read_bytes()
    summary = json.loads((run / "summary.json").read_text())
    assert summary["job"] == "hal-arm-demo" and summary["exit_status"] == 0
    assert summary["brakes_applied"] == 6 and len(summary["joints"]) == 6
    assert all(abs(j["reached"] - j["target"]) < 0.005 for j in summary["joints"])
    assert summary["bus"]["frames"] == len(log.read_text().splitlines())
    assert summary["emcy"] == [] and summary["real_time_factor"] > 0
    assert (run / "bus_load.png").read_bytes()[:4] == b"\x89PNG"
    assert (run / "summary.txt").read_text().startswith("hal-arm-demo: exit 0\n")
    with pytest.raises(SystemExit) as exc:
        arm_main(["--sync-ms", "0.5", "--out", str(tmp_path / "refused")])
    assert exc.value.code == 2
