"""The host checks each drive's identity (0x1018 vendor id and product code) against the EDS
it was configured with, at boot, before it configures or enables anything (embedded arm)."""

from __future__ import annotations

import pytest

from hal_hil.embedded import EmbeddedRobot
from hal_hil.master import MasterError


@pytest.mark.parametrize(("sub", "what", "wrong"), [(1, "vendor", 0x00000BAD),
                                                   (2, "product code", 0x00000403)])
def test_a_drive_of_another_identity_is_refused_naming_node_and_object(sub, what, wrong):
    with EmbeddedRobot() as robot:
        node3 = robot.arm.nodes[2]
        right = node3.od[0x1018][sub].default
        assert right != wrong
        # the drive's own dictionary: what it answers after the master's reset node
        node3.od[0x1018][sub].default = wrong
        frames = []
        robot.arm.wire.monitors.append(frames.append)
        with pytest.raises(MasterError) as err:
            robot.master.boot(timeout_s=0.5)
        msg = str(err.value)
        assert "node 3 (j3_boom)" in msg
        assert f"identity {what}" in msg
        assert f"0x{wrong:08X}" in msg and f"0x{right:08X}" in msg
        # the drive answered its identity: the upload of 0x1018:sub went to node 3 ...
        requests = [bytes(f.data) for f in frames if f.arbitration_id == 0x603]
        assert bytes([0x40, 0x18, 0x10, sub]) in [u[:4] for u in requests]
        # ... and nothing was configured or enabled after it: no download to node 3, no
        # NMT start, no controlword
        after = [u[:4] for u in requests].index(bytes([0x40, 0x18, 0x10, sub]))
        assert all(u[0] & 0xE0 != 0x20 for u in requests[after:])  # no download initiate
        assert not any(f.arbitration_id == 0x000 and bytes(f.data)[:1] == b"\x01"
                       for f in frames)
        assert not any(0x201 <= f.arbitration_id <= 0x27F for f in frames)
        assert node3.drive.brake.is_closed and node3.drive.statusword & 0x4F == 0x40


def test_an_eds_of_another_product_is_refused_at_boot_as_one_line_and_exit_2(tmp_path, capsys):
    from hal_hil.cli import main
    from hal_hil.embedded import CONFIGS
    from tests.test_host_safety import copy_configs

    eds = (CONFIGS / "servo_drive.eds").read_text()
    block = "[1018sub2]\nParameterName=Product code\nObjectType=0x7\nDataType=0x0007\n" \
            "AccessType=ro\nDefaultValue=0x00000402\n"
    assert block in eds
    eds = eds.replace(block, block.replace("0x00000402", "0x00005020"))  # the plain drive's
    cfg = copy_configs(tmp_path, (CONFIGS / "robot.yaml").read_text(), eds)
    assert main(["--config", str(cfg), "--out", str(tmp_path / "run"), "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "node 1 (j1_waist)" in err[0] and "identity product code" in err[0]
    assert "0x00000402" in err[0] and "0x00005020" in err[0]
