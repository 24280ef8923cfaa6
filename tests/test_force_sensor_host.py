"""The host's wrist force/torque sensor (hal_hil/force_sensor.py) on the in-process bus with the
firmware node directly: booted and configured from its EDS with the drives, its two TPDOs
decoded into a scaled wrench of one SYNC, saturation, staleness, a lost and a rebooted node."""

from __future__ import annotations

import math
import struct

import pytest

from firmware_model.ft_sensor import FT_EDS
from hal_hil.force_sensor import AXIS_OBJECTS, eds_tpdos
from hal_hil.master import MasterError
from sim_bridge.inproc_bus import FaultRule
from tests.test_hand_host import SENSOR, Bench, robot_yaml

WRENCH = (1.0, -2.0, 9.81, 0.1, 0.0, -0.05)


class Scripted:
    """A wrench that changes at every sample: Fx = the number of reads (so each SYNC's
    sample says which it was), the rest constant."""

    def __init__(self) -> None:
        self.reads = 0

    def __call__(self):
        self.reads += 1
        return (self.reads * 0.01, *WRENCH[1:])


@pytest.fixture
def bench(tmp_path):
    b = Bench(tmp_path, wrench=lambda: WRENCH)
    yield b
    b.close()


def sensor(b: Bench):
    assert b.master.force_sensor is not None
    return b.master.force_sensor


def test_boot_configures_the_sensor_from_its_eds(bench):
    bench.start()
    fs = sensor(bench)
    writes = {(i, s): int.from_bytes(d, "little") for i, s, d in bench.sdo_writes(SENSOR)}
    assert writes[(0x1A00, 1)] == 0x71300110 and writes[(0x1A01, 3)] == 0x71300610
    assert writes[(0x1800, 1)] == 0x180 + SENSOR and writes[(0x1801, 2)] == 1
    assert writes[(0x1017, 0)] == 100 and writes[(0x1006, 0)] == 10_000
    reads = {struct.unpack_from("<HB", d, 1) for d in bench.data(0x600 + SENSOR)
             if d[0] == 0x40}
    assert {(0x1018, 1), (0x1018, 2), (0x2A10, 1), (0x2A10, 2)} <= reads
    assert fs.configured and bench.sensor_node.nmt.state.name == "OPERATIONAL"
    assert fs.force_resolution == pytest.approx(0.01) and fs.torque_resolution == \
        pytest.approx(0.001)


def test_the_wrench_arrives_scaled(bench):
    m = bench.start()
    fs = sensor(bench)
    got = fs.wrench()
    for g, w, res in zip(got, WRENCH, (0.01,) * 3 + (0.001,) * 3, strict=True):
        assert abs(g - w) <= res / 2 + 1e-9
    assert fs.force(2) == pytest.approx(9.81, abs=0.005) and fs.torque(0) == \
        pytest.approx(0.1, abs=5e-4)
    assert fs.magnitude() == pytest.approx(math.hypot(1.0, 2.0, 9.81), abs=0.01)
    assert fs.counts == (100, -200, 981, 100, 0, -50)
    assert fs.sample_sync is not None and fs.age() <= 1 and not fs.stale
    assert fs.samples >= 4 and fs.saturated() == 0 and not fs.lost
    with pytest.raises(IndexError):
        fs.force(3)
    assert m.sync_count - fs.sample_sync <= 1


def test_a_sample_is_one_syncs_both_tpdos(tmp_path):
    script = Scripted()
    b = Bench(tmp_path, wrench=script)
    try:
        b.start()
        fs = sensor(b)
        b.clock.sleep(0.1)
        node = b.sensor_node
        # the host's last complete sample is the node's last, both TPDOs of that SYNC
        assert fs.counts == tuple(node.counts) and fs.counts[0] == script.reads
        k0, n0 = fs.sample_sync, fs.samples
        b.clock.sleep(0.05)
        assert fs.sample_sync - k0 == fs.samples - n0 == 5  # one per SYNC of 10 ms
    finally:
        b.close()


def test_saturation_is_seen(bench):
    bench.start()
    fs = sensor(bench)
    bench.wrench = lambda: (500.0, 0.0, 0.0, 0.0, -50.0, 0.0)
    bench.clock.sleep(0.05)
    assert fs.counts[0] == 32767 and fs.counts[4] == -32767
    assert fs.saturated() == 0b10001 and 0xFF30 in fs.emcy_log


def test_a_missing_tpdo_makes_the_sample_stale_not_lost(bench):
    m = bench.start()
    fs = sensor(bench)
    bench.wire.faults.append(FaultRule("drop", can_id=0x280 + SENSOR, count=10**6))
    k = fs.sample_sync
    bench.clock.sleep(0.1)
    assert fs.sample_sync == k  # TPDO1 alone is no sample
    assert fs.stale and not fs.lost and fs.age() == m.sync_count - k > 3


def test_a_silent_sensor_is_lost(bench):
    bench.start()
    fs = sensor(bench)
    seen = []
    fs.on_lost = seen.append
    bench.sensor_node.power_off()
    bench.clock.sleep(0.5)
    assert fs.lost and fs.stale and seen == [fs]


def test_a_sensor_that_reboots_is_configured_again_by_service(bench):
    m = bench.start()
    fs = sensor(bench)
    m.send(0x000, bytes([0x81, SENSOR]))  # its own reset: back in pre-operational, defaults
    bench.clock.sleep(0.05)
    assert fs.rebooted and fs.lost
    m.service()
    assert not fs.rebooted and not fs.lost
    n = fs.samples
    bench.clock.sleep(0.05)
    assert fs.samples > n and bench.sensor_node.hb_period_us == 100_000


def test_the_config_resolution_wins(tmp_path):
    text = f"""force_sensor:
  name: wrist
  node_id: {SENSOR}
  eds: {FT_EDS}
  force_resolution: 0.02
"""
    b = Bench(tmp_path, wrench=lambda: WRENCH, yaml=robot_yaml(tmp_path, sensor=text))
    try:
        b.start()
        fs = sensor(b)
        assert fs.force_resolution == 0.02 and fs.force(0) == pytest.approx(2.0)
    finally:
        b.close()


def test_an_eds_that_maps_no_axes_is_refused(tmp_path):
    import canopen

    od = canopen.import_od(str(FT_EDS), SENSOR)
    assert [(i, s) for p in eds_tpdos(od, "x") for i, s, _ in p.entries] == list(AXIS_OBJECTS)
    od[0x1801][1].default |= 0x80000000  # TPDO2 disabled: no torques
    with pytest.raises(MasterError, match="0x7130:04, 0x7130:05, 0x7130:06"):
        eds_tpdos(od, "x")


def test_bad_sensor_config_names_the_key(tmp_path):
    from hal_hil.config import ConfigError, load_robot_config

    text = f"force_sensor:\n  node_id: {SENSOR}\n  eds: nowhere.eds\n"
    with pytest.raises(ConfigError) as err:
        load_robot_config(robot_yaml(tmp_path, sensor=text))
    assert err.value.key == "force_sensor.eds" and "no such file" in err.value.reason
