"""vcan tier: ``hal-hil`` as its own process against ``hal-sim`` on vcan0, candump capturing:
SIGINT and SIGTERM once the move runs leave every drive in Switch on disabled with its brake
closed within a second (asserted on the candump log) and exit 130 / 143; and the host drives a
rack of plain CiA 402 drives (another vendor's EDS, no manufacturer objects) unchanged."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from hal_hil import cia402
from tests.vcan.guest import (
    CANDUMP,
    LINE,
    ROOT,
    SYNCS_IN_2_S,
    robot_config,
    skip_module_unless_vcan0,
)

pytestmark = pytest.mark.vcan
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}

skip_module_unless_vcan0()


class Rig:
    """candump and hal-sim as processes; ``hal_hil(...)`` starts the host."""

    def __init__(self, tmp_path: Path, rack: str) -> None:
        self.log = tmp_path / "candump.log"
        with self.log.open("w") as out:
            self.candump = subprocess.Popen(CANDUMP, stdout=out)
        self.sim = subprocess.Popen(
            [sys.executable, "-m", "sim_bridge.cli", "--config", str(ROOT / "configs" / rack),
             "--interface", "socketcan", "--channel", "vcan0",
             "--out", str(tmp_path / "sim-run"), "--no-plots"], cwd=ROOT,
            stderr=subprocess.PIPE, text=True, env=ENV)
        time.sleep(2.5)  # hal-sim up (its boot-ups are missed: the host resets the nodes)

    def hal_hil(self, config: Path, *args: str) -> subprocess.Popen:
        self.out = config.parent / "run"
        return subprocess.Popen(
            [sys.executable, "-m", "hal_hil.cli", "--config", str(config),
             "--enable-timeout", "10", "--out", str(self.out), "--no-plots", *args],
            cwd=ROOT, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True, env=ENV)

    def close(self) -> list[tuple[float, int, bytes]]:
        self.sim.send_signal(signal.SIGINT)
        try:
            self.sim.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            self.sim.kill()
        self.candump.send_signal(signal.SIGINT)
        self.candump.wait(timeout=5)
        lines = self.log.read_text().splitlines()
        assert lines and all(LINE.match(line) for line in lines)
        frames = []
        for line in lines:
            stamp, _, frame = line.split()
            can_id, _, data = frame.partition("#")
            frames.append((float(stamp.strip("()")), int(can_id, 16), bytes.fromhex(data)))
        return frames


def words(frames, can_id: int, since: float = 0.0) -> list[tuple[float, int]]:
    return [(t, struct.unpack_from("<H", d)[0]) for t, i, d in frames
            if i == can_id and t >= since and len(d) >= 2]


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_every_drive_within_a_second(tmp_path, sig, code):
    rig = Rig(tmp_path, "stanford_arm.yaml")
    program = tmp_path / "long.al"
    program.write_text("MOVE ARM TO (0.3 rad, 0.2 rad, 0.1 m, 0.4 rad, -0.3 rad, 0.5 rad)\n"
                       "  WITH DURATION = 3 s;\n")
    host = rig.hal_hil(robot_config(tmp_path, "robot.yaml"), "run", str(program))
    try:
        out = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = host.stdout.readline()
            out.append(line)
            if "started on SYNC" in line or not line:
                break
        assert "started on SYNC" in out[-1], ("".join(out), host.stderr.read()[-2000:])
        time.sleep(0.8)  # mid-move, every brake open
        sent = time.time()
        host.send_signal(sig)
        rc = host.wait(timeout=20)
        err = host.stderr.read()
    finally:
        if host.poll() is None:
            host.kill()
        frames = rig.close()
    assert rc == code, err[-2000:]
    for n in range(1, 7):
        assert words(frames, 0x200 + n)[-1][1] == cia402.DISABLE_VOLTAGE, n
        before = [sw for t, sw in words(frames, 0x180 + n) if t < sent]
        assert before and cia402.state_of(before[-1]) is cia402.State.OPERATION_ENABLED, \
            f"node {n} was not moving when the signal came"
        after = words(frames, 0x180 + n, since=sent)
        safe = [t for t, sw in after if cia402.state_of(sw) is cia402.State.SWITCH_ON_DISABLED
                and not sw & 0x4000]  # bit 14: this drive's "brake open"
        assert safe and safe[0] - sent < 1.0, (n, after[-5:], err[-3000:])
        assert cia402.state_of(after[-1][1]) is cia402.State.SWITCH_ON_DISABLED


def test_hal_hil_drives_plain_cia402_drives_served_by_hal_sim(tmp_path):
    rig = Rig(tmp_path, "stanford_arm_plain.yaml")
    host = rig.hal_hil(robot_config(tmp_path, "robot_plain.yaml"))  # the bundled example
    try:
        out, err = host.communicate(timeout=120)
    finally:
        if host.poll() is None:
            host.kill()
        frames = rig.close()
    assert host.returncode == 0, (out, err[-2000:])
    assert out.count("STARTED|TERMINATED") == 6, out
    assert "feed-forward off" in out
    ids = [i for _, i, _ in frames]
    # the plain drives were only ever asked for standard objects
    sdo = {struct.unpack_from("<H", d, 1)[0] for _, i, d in frames
           if 0x601 <= i <= 0x67F and len(d) == 8 and d[0] & 0xE0 in (0x20, 0x40)}
    assert not [hex(i) for i in sdo if 0x2000 <= i <= 0x5FFF]
    assert 0x60C2 in sdo and ids.count(0x080) > SYNCS_IN_2_S
    for n in range(1, 7):
        assert words(frames, 0x200 + n)[-1][1] == cia402.DISABLE_VOLTAGE
        assert cia402.state_of(words(frames, 0x180 + n)[-1][1]) is \
            cia402.State.SWITCH_ON_DISABLED
    # the run folder's own log (the master's frames both ways) reads as candump's does
    assert all(LINE.match(x) for x in (rig.out / "candump.log").read_text().splitlines())
    own = list(can.CanutilsLogReader(str(rig.out / "candump.log")))
    theirs = {i for _, i, _ in frames}
    ids_own = {m.arbitration_id for m in own}
    assert ids_own <= theirs and {0x000, 0x080, 0x77F} <= ids_own
    for n in range(1, 7):  # sent (RPDO, SDO requests) and received (TPDO, SDO answers)
        assert {0x180 + n, 0x200 + n, 0x580 + n, 0x600 + n} <= ids_own
    assert sum(m.arbitration_id == 0x080 for m in own) > SYNCS_IN_2_S
    assert json.loads((rig.out / "summary.json").read_text())["exit_status"] == 0
