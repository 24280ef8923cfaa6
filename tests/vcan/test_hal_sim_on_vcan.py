"""vcan tier: hal-sim as its own process on SocketCAN vcan0, driven from this process with the
canopen library, the traffic captured by can-utils' candump. Runs inside User-Mode Linux
(tools/vcan-vm), where vcan0 exists; `.ci/run` does that."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import time

import can
import canopen
import pytest

from firmware_model import DEFAULT_EDS
from tests.vcan.guest import CANDUMP, LINE, ROOT, skip_module_unless_vcan0

pytestmark = pytest.mark.vcan


skip_module_unless_vcan0()


def wait_for(pred, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def test_hal_sim_serves_a_canopen_master_on_vcan0(tmp_path):
    log = tmp_path / "candump.log"
    with log.open("w") as out:
        candump = subprocess.Popen(CANDUMP, stdout=out)
    net = canopen.Network()
    net.connect(interface="socketcan", channel="vcan0")
    seen: dict[int, list[bytes]] = {}
    net.notifier.add_listener(_Recorder(seen))
    nodes = [net.add_node(canopen.RemoteNode(i, str(DEFAULT_EDS))) for i in range(1, 7)]
    time.sleep(0.3)  # candump and the master are listening before the drives boot
    sim = subprocess.Popen([sys.executable, "-m", "sim_bridge.cli", "--interface", "socketcan",
                            "--channel", "vcan0", "--out", str(tmp_path / "sim-run"), "--no-plots"],
                           cwd=ROOT, stderr=subprocess.PIPE, text=True,
                           env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        wait_for(lambda: all(seen.get(0x700 + n.id) for n in nodes), 30, "six boot-ups")
        for n in nodes:
            assert n.sdo[0x1000].raw == 0x00020192
            assert n.sdo[0x1018][1].raw == 0x00000A1A
        shoulder = nodes[1]
        shoulder.sdo[0x1017].raw = 100
        # only the shoulder goes operational: five more drives' three TPDOs a SYNC would be
        # 1,800 frames/s for this process and candump to receive on the guest's one CPU
        shoulder.nmt.state = "OPERATIONAL"
        shoulder.sdo[0x6060].raw = 8
        start = shoulder.sdo[0x6064].raw
        shoulder.sdo[0x607A].raw = start
        shoulder.sdo[0x1006].raw = 10_000
        for cw in (0x06, 0x07, 0x0F):
            shoulder.sdo[0x6040].raw = cw
        net.sync.start(0.01)
        cpu = 131072 * 160 / (2 * 3.141592653589793)
        goal = start + round(0.15 * cpu)
        for k in range(150):  # 1.5 s of streamed targets: a ramp of 0.15 rad
            target = start + (goal - start) * min(1.0, k / 100)
            net.send_message(0x302, struct.pack("<ih", round(target), 0))
            time.sleep(0.01)
        def at_goal() -> bool:  # the last TPDO1 this process has read (it may read late)
            positions = [struct.unpack_from("<HiB", d)[1] for d in seen.get(0x182, [])]
            return bool(positions) and abs(positions[-1] - goal) < 0.01 * cpu

        wait_for(at_goal, 5, "the shoulder's TPDO1 within 10 mrad of its goal")
        net.sync.stop()  # the master stops: the shoulder (0x1006 set) must fault
        wait_for(lambda: any(d[:2] == b"\x10\xff" for d in seen.get(0x82, [])), 5,
                 "EMCY 0xFF10 (SYNC lost)")
        sim.send_signal(signal.SIGINT)
        _, err = sim.communicate(timeout=20)
        assert sim.returncode == 0, err
        assert "brakes applied on 6 drives" in err
        assert "node 2 (j2_shoulder): NMT OPERATIONAL, OPERATION_ENABLED, brake open" in err
    except BaseException:
        if sim.poll() is None:
            sim.kill()
        print("hal-sim said:", sim.communicate(timeout=10)[1], file=sys.stderr)
        raise
    finally:
        if sim.poll() is None:
            sim.kill()
        net.disconnect()
        time.sleep(0.2)
        candump.send_signal(signal.SIGINT)
        candump.wait(timeout=5)

    lines = log.read_text().splitlines()
    assert lines and all(LINE.match(line) for line in lines), lines[:3]
    frames = [(line.split()[2].split("#")) for line in lines]
    ids = [int(i, 16) for i, _ in frames]
    for node in range(1, 7):
        assert [f"{0x700 + node:03X}", "00"] in frames  # boot-up as candump saw it
    assert ids.count(0x080) >= 100  # the master's SYNCs
    hb = [d for i, d in frames if i == "702"]
    assert hb.count("05") >= 10  # heartbeats, operational
    # TPDO1 is synchronous (transmission type 1): one per SYNC, never before its SYNC. Counted,
    # not timed: on a starved guest a drive may answer SYNC k after SYNC k+1 is on the wire.
    first = ids.index(0x182)
    answered = max(k for k in range(first) if ids[k] == 0x080)  # the SYNC the first answers
    syncs_so_far = tpdos_so_far = 0
    for i in ids[answered:]:
        syncs_so_far += i == 0x080
        tpdos_so_far += i == 0x182
        assert tpdos_so_far <= syncs_so_far, "a TPDO1 with no SYNC before it"
    assert tpdos_so_far >= 0.9 * syncs_so_far, (tpdos_so_far, syncs_so_far)
    assert ["082", "10FF" + frames[[i for i, _ in frames].index("082")][1][4:]] in frames
    msgs = list(can.CanutilsLogReader(str(log)))  # python-can reads can-utils' format
    # hal-sim's own run folder: what it received (the master's SYNCs) and sent (its TPDOs)
    own = (tmp_path / "sim-run" / "candump.log").read_text().splitlines()
    assert own and all(LINE.match(line) for line in own), own[:3]
    own_ids = [int(line.split()[2].split("#")[0], 16) for line in own]
    assert own_ids.count(0x080) >= 0.9 * ids.count(0x080) and 0x182 in own_ids
    sim_summary = json.loads((tmp_path / "sim-run" / "summary.json").read_text())
    assert sim_summary["job"] == "hal-sim" and sim_summary["syncs"] == own_ids.count(0x080)
    assert len(msgs) == len(lines)
    # hal-hil decode reads what candump captured: the SDO writes this test made, by value
    out = subprocess.run([sys.executable, "-m", "hal_hil.cli", "decode", str(log), "--json",
                          "--node", "2", "--kind", "sdo"], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    done = {(f["index"], f["sub"]): f.get("value") for f in
            (json.loads(x)["fields"] for x in out.stdout.splitlines())
            if f.get("service") == "write" and f.get("step") == "done"}
    assert done[(0x1017, 0)] == 100 and done[(0x6060, 0)] == 8
    assert done[(0x1006, 0)] == 10_000
    assert done[(0x607A, 0)] == start


class _Recorder(can.Listener):
    def __init__(self, seen: dict[int, list[bytes]]) -> None:
        self.seen = seen

    def on_message_received(self, msg: can.Message) -> None:
        self.seen.setdefault(msg.arbitration_id, []).append(bytes(msg.data))
