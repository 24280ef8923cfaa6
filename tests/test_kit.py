"""The test kit as a user's project uses it (hal-hil's pytest plugin, docs/testing.md):
candump-driven assertions, a golden log, replay into the host and into the rack, a failing
test's log kept, and the kit's tests under pytest-xdist."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hal_hil.cia402 import State
from hal_hil.testing import (
    CandumpLog,
    assert_joint_at,
    compare_frames,
    replay_into_host,
    replay_into_rack,
)

pytest_plugins = ["pytester"]
SHORT = "MOVE j1_waist TO (0.1 rad) VIA (0.05 rad) WHERE DURATION = 0.3 s WITH DURATION = 0.6 s;\n"
WAIST_COUNTS = 131072 * 100 / (2 * 3.141592653589793)  # robot.yaml: encoder x gear per rad


def test_a_program_checked_on_its_candump_log(hal_hil_embedded):
    arm = hal_hil_embedded()
    pr = arm.run(SHORT)
    assert not pr.failures
    log = arm.log()
    log.assert_sdo_write(1, 0x1017, 0, 100)  # the drive's heartbeat, as robot.yaml says
    log.assert_sdo_write(1, 0x60C2, 1)  # the interpolation period, from the SYNC period
    log.assert_no_emcy()
    (asked,) = log.assert_in_order(r"RPDO1 node 1: 0x6040 Controlword = 0x000F")
    enabled = log.assert_state_reached(1, State.OPERATION_ENABLED, within_syncs=2,
                                       after=asked.timestamp)
    log.assert_state_reached(1, "Switched on", within_syncs=200, after=enabled)  # brakes
    log.assert_in_order(r"NMT .*reset", r"node 1: CiA 402 .*-> Operation enabled",
                        r"node 1: CiA 402 Operation enabled -> Switched on")
    end = log.frames[-1][0]
    assert_joint_at(log, 1, end, 0.1, 1e-3, WAIST_COUNTS)
    with pytest.raises(AssertionError, match="no SDO write of 0x1017:00 = 999 to node 1"):
        log.assert_sdo_write(1, 0x1017, 0, 999)
    with pytest.raises(AssertionError, match="did not reach Fault within 5 SYNCs"):
        log.assert_state_reached(2, State.FAULT, within_syncs=5)


def test_the_same_program_matches_its_golden_log(hal_hil_embedded, hal_hil_golden):
    arm = hal_hil_embedded()
    arm.run(SHORT)
    hal_hil_golden(arm, "short_move")


def test_replay_into_the_host_gives_the_recorded_host_frames(hal_hil_embedded, tmp_path):
    arm = hal_hil_embedded()
    arm.run(SHORT)
    arm.close()  # stops every drive, as a run ends; the log is complete
    program = tmp_path / "short.al"
    program.write_text(SHORT)
    now, recorded = replay_into_host(arm.log_path, program)
    assert len(recorded) > 300
    assert compare_frames(now[:len(recorded)], recorded) is None


def test_replay_into_the_rack_gives_the_recorded_drive_frames(hal_hil_embedded):
    arm = hal_hil_embedded()
    arm.run(SHORT)
    arm.close()
    now, recorded = replay_into_rack(arm.log_path)
    assert len(recorded) > 300
    assert compare_frames(now[:len(recorded)], recorded) is None


def test_a_failing_test_keeps_its_candump_log_beside_the_report(pytester):
    pytester.makepyfile(test_user="""
def test_fails(hal_hil_embedded):
    arm = hal_hil_embedded()
    arm.run("PAUSE 0.05 s;")
    assert False, "on purpose"
""")
    result = pytester.runpytest("-p", "no:cacheprovider", "--hal-hil-logs", "kept")
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(["*hal-hil candump log*", "*kept/test_user.py_test_fails.log*"])
    kept = pytester.path / "kept" / "test_user.py_test_fails.log"
    assert CandumpLog(kept).syncs  # a real log, decoded


@pytest.mark.skipif(os.environ.get("HAL_HIL_KIT_INNER") == "1", reason="the inner run itself")
def test_the_kit_runs_under_xdist():
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "2", "-p", "no:cacheprovider",
                        "tests/test_kit.py", "-k", "candump_log or golden or rack"],
                       cwd=root, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "HAL_HIL_KIT_INNER": "1"})
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "passed" in r.stdout and "failed" not in r.stdout
