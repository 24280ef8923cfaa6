"""The vcan tier's one place for what the User-Mode Linux guest needs of the configs.

The guest has one CPU, shared by hal-sim, the host (or this test process) and candump, and
under UML every system call costs 60-120 us (no vDSO: reading the clock is one), some 100
times native. Measured on this machine: hal-sim's six drives ticking at 1 kHz take about a
third of the guest's CPU by themselves, the host at 20 ms SYNC about half. So the tier runs:

* SYNC every 40 ms (``SYNC_US``), a quarter of the default's frames: each costs every
  process that receives it some 300 us of system calls, and the host's share of a SYNC (its
  targets, feedback, servo level) is most of what it does;
* heartbeat margins wide enough that a guest starved for a second does not read as a lost
  drive (``NODE_TIMEOUT_MS``, ``DRIVE_TIMEOUT_MS``);
* without the host's dynamics model, where a test says so (the drives' PID alone);
* candump with an 8 MiB socket buffer (``CANDUMP``, its ``-r``): it stamps each frame as the
  kernel receives it, so reading late is harmless, but with the default 212 KB (some 270
  frames) a candump starved for a quarter second lost the host's last controlwords.
"""

from __future__ import annotations

import re
import socket
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LINE = re.compile(r"^\(\d{10}\.\d{6}\) vcan0 [0-9A-F]{3}#[0-9A-F]*$")  # a candump -L line
SYNC_US = 40000
SYNCS_IN_2_S = 2_000_000 // SYNC_US  # at least this many SYNCs: a move of 2 s or more ran
NODE_TIMEOUT_MS = 3000
DRIVE_TIMEOUT_MS = 4000
CANDUMP = ["candump", "-L", "-r", str(8 << 20), "vcan0"]  # as root: SO_RCVBUFFORCE
FILES = ("servo_drive.eds", "plain_drive.eds", "stanford_arm.xml")


def _copy_files(tmp_path: Path) -> None:
    for f in FILES:
        (tmp_path / f).write_text((ROOT / "configs" / f).read_text())


def robot_config(tmp_path: Path, name: str, model: bool = False) -> Path:
    """configs/<name> for the host on vcan0, with the guest's SYNC and margins."""
    text = (ROOT / "configs" / name).read_text()
    text = text.replace("sync_period_us: 10000", f"sync_period_us: {SYNC_US}")
    text = text.replace("interface: inproc", "interface: socketcan").replace(
        "channel: arm", "channel: vcan0").replace(
        "node_timeout_ms: 350", f"node_timeout_ms: {NODE_TIMEOUT_MS}").replace(
        "drive_timeout_ms: 500", f"drive_timeout_ms: {DRIVE_TIMEOUT_MS}")
    if not model:
        text = text.replace("model: stanford_arm.xml", "")
    p = tmp_path / name
    p.write_text(text)
    _copy_files(tmp_path)
    return p


def vcan0_up() -> bool:
    """Can this process bind a raw CAN socket to vcan0?"""
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
        s.bind(("vcan0",))
        s.close()
        return True
    except (OSError, AttributeError):
        return False


def skip_module_unless_vcan0() -> None:
    """At a vcan test module's top: skip the whole module where there is no vcan0."""
    if not vcan0_up():
        pytest.skip("no SocketCAN vcan0 here: run this tier with tools/vcan-vm",
                    allow_module_level=True)
