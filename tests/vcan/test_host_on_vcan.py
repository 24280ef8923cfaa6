"""vcan tier: the host (hal_hil's master, real time, SYNC from the kernel's broadcast manager)
drives hal-sim's six drives on vcan0 through a CSP move; candump captures the bus."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import can
import numpy as np
import pytest

from hal_hil.clock import WallClock
from hal_hil.config import load_robot_config
from hal_hil.master import Master
from hal_hil.motion import STARTED, TERMINATED, MotionRuntime
from hal_hil.trajectory import GoTable, Via
from tests.vcan.guest import (
    CANDUMP,
    LINE,
    ROOT,
    SYNC_US,
    SYNCS_IN_2_S,
    robot_config,
    skip_module_unless_vcan0,
)

pytestmark = pytest.mark.vcan

skip_module_unless_vcan0()


def test_host_moves_the_arm_served_by_hal_sim(tmp_path):
    cfg_path = robot_config(tmp_path, "robot.yaml", model=True)  # margins: tests/vcan/guest.py
    cfg = load_robot_config(cfg_path)
    log = tmp_path / "candump.log"
    with log.open("w") as out:
        candump = subprocess.Popen(CANDUMP, stdout=out)
    sim = subprocess.Popen([sys.executable, "-m", "sim_bridge.cli", "--interface", "socketcan",
                            "--channel", "vcan0", "--out", str(tmp_path / "sim-run"), "--no-plots"],
                           cwd=ROOT, stderr=subprocess.PIPE, text=True,
                           env={**os.environ, "PYTHONUNBUFFERED": "1"})
    bus = can.Bus(interface="socketcan", channel="vcan0")
    master = Master(cfg, bus, WallClock())
    try:
        time.sleep(2.0)  # hal-sim up (its boot-ups are missed: the master resets the nodes)
        master.boot(timeout_s=20)
        master.start_sync()
        time.sleep(0.3)
        rt = MotionRuntime(master)  # no dynamics model: the drives' PID alone
        rt.enable_timeout_s = 10.0  # one guest CPU shared by three processes
        q0 = np.array([link.position for link in master.joints.values()])
        goal = q0 + np.array([0.2, 0.1, 0.05, 0.3, -0.2, 0.4])
        go = GoTable(tuple(q0), (Via(tuple(goal), 1500, 1),))
        device = rt.start_move(rt.prepare_move(go), 0b111111)
        rt.wait(device, 20.0)
        assert device.status() == {n: STARTED | TERMINATED for n in rt.names}
        rest = rt.terminate(device, timeout_s=10.0)
        goal = np.array(go.vias[-1].positions)
        assert np.abs(np.array(list(rest.values())) - goal).max() < 0.01
    except BaseException:
        statuses = {n: hex(link.statusword) for n, link in master.joints.items()}
        print("statuswords:", statuses, "emcy:", {n: link.emcy_log for n, link in
                                                 master.joints.items()}, file=sys.stderr)
        raise
    finally:
        master.close()
        bus.shutdown()
        sim.send_signal(signal.SIGINT)
        try:
            print("hal-sim said:", sim.communicate(timeout=20)[1][-3000:], file=sys.stderr)
        except subprocess.TimeoutExpired:
            sim.kill()
        candump.send_signal(signal.SIGINT)
        candump.wait(timeout=5)
    lines = log.read_text().splitlines()
    assert lines and all(LINE.match(line) for line in lines)
    ids = [int(line.split()[2].split("#")[0], 16) for line in lines]
    assert ids.count(0x080) > SYNCS_IN_2_S  # SYNC from the broadcast manager
    # targets of a 1.5 s move, one per joint and SYNC
    assert sum(1 for i in ids if 0x301 <= i <= 0x306) > 6 * int(0.9 * 1_500_000 / SYNC_US)
    assert ids.count(0x77F) >= 10  # the master's heartbeat
