"""The wrist force/torque sensor node (firmware_model/ft_sensor.py, docs/ft-sensor.md): its
objects by SDO from a canopen client that loads configs/ft_sensor.eds, its two TPDOs on SYNC
(scaled, rounded, saturated), NMT states, heartbeat, EMCY, tare, and the EDS it ships."""

from __future__ import annotations

import math
import struct
from types import SimpleNamespace

import canopen
import pytest

from firmware_model.ft_sensor import EMCY_SATURATED, FT_EDS, ForceTorqueNode
from firmware_model.ft_sensor_objects import (
    DEVICE_TYPE,
    FORCE_RESOLUTION,
    PRODUCT_CODE,
    TORQUE_RESOLUTION,
    VENDOR_ID,
    render_eds,
)
from sim_bridge.virtual_link import VirtualLink

NODE = 9
F32_FORCE = struct.unpack("<f", struct.pack("<f", FORCE_RESOLUTION))[0]  # (REAL32 on the bus)
F32_TORQUE = struct.unpack("<f", struct.pack("<f", TORQUE_RESOLUTION))[0]


class Wrench:
    """A scripted wrench: set ``value``; counts how often the node sampled it."""

    def __init__(self, value=(0.0,) * 6) -> None:
        self.value = tuple(value)
        self.reads = 0

    def __call__(self):
        self.reads += 1
        return self.value


@pytest.fixture
def rig():
    wrench = Wrench()
    node = ForceTorqueNode(NODE, wrench)
    link = VirtualLink([node], lambda dt: None)  # (any node with on_frame/tick: duck-typed)
    master = link.add_master(NODE, FT_EDS)
    link.power_on()
    return SimpleNamespace(node=node, link=link, master=master, wrench=wrench)


def tpdos(link, k=None):
    """(force counts, torque counts) of each SYNC, decoded from the wire."""
    f = [struct.unpack("<hhh", d) for d in link.frames_with_id(0x180 + NODE)]
    t = [struct.unpack("<hhh", d) for d in link.frames_with_id(0x280 + NODE)]
    return list(zip(f, t, strict=True))


def start(link) -> None:
    link.deliver(0x000, bytes([0x01, NODE]))


# ---- the dictionary and its EDS --------------------------------------------------------------
def test_committed_eds_is_the_rendered_table():
    assert FT_EDS.read_text() == render_eds()


def test_eds_loads_with_canopen_and_carries_the_firmware_defaults():
    od = canopen.import_od(str(FT_EDS), NODE)
    assert od[0x1000].default == DEVICE_TYPE == 0x00020194  # CiA 404, analog input block
    assert od[0x1018][1].default == VENDOR_ID and od[0x1018][2].default == PRODUCT_CODE
    assert math.isclose(od[0x2A10][1].default, FORCE_RESOLUTION)
    assert math.isclose(od[0x2A10][2].default, TORQUE_RESOLUTION)
    assert not od[0x2A10][1].writable and not od[0x7130][1].writable
    assert [od[0x1A00][i].default for i in range(4)] == [3, 0x71300110, 0x71300210, 0x71300310]
    assert [od[0x1A01][i].default for i in range(4)] == [3, 0x71300410, 0x71300510, 0x71300610]
    assert od[0x1800][1].default == 0x180 + NODE and od[0x1800][2].default == 1
    assert od[0x1801][1].default == 0x280 + NODE and od[0x1801][2].default == 1
    assert 0x1400 not in od and 0x1600 not in od  # a sensor has no RPDO
    assert all(od[0x7130][i].pdo_mappable for i in range(1, 7))


def test_a_host_configures_the_tpdos_from_the_eds_alone(rig):
    link, master, wrench = rig.link, rig.master, rig.wrench
    master.tpdo.read(from_od=True)  # canopen's PDO maps straight from the EDS
    assert [v.index for v in master.tpdo[1].map] == [0x7130] * 3
    assert [v.subindex for v in master.tpdo[2].map] == [4, 5, 6]
    assert master.tpdo[1].cob_id == 0x180 + NODE and master.tpdo[1].trans_type == 1
    wrench.value = (1.0, 2.0, 3.0, 0.1, 0.2, 0.3)
    start(link)
    link.sync()
    assert master.tpdo[1].map[0].raw == 100 and master.tpdo[2].map[2].raw == 300
    assert math.isclose(master.tpdo[1].map[2].raw * F32_FORCE, 3.0, rel_tol=1e-6)


# ---- SDO ------------------------------------------------------------------------------------
def test_sdo_reads_of_identity_scale_and_values(rig):
    link, master, wrench = rig.link, rig.master, rig.wrench
    assert master.sdo[0x1000].raw == 0x00020194
    assert master.sdo[0x1018][2].raw == PRODUCT_CODE
    assert master.sdo[0x1018][4].raw == 0x46540000 + NODE
    assert master.sdo[0x2A10][1].raw == pytest.approx(FORCE_RESOLUTION)
    assert master.sdo[0x2A10][2].raw == pytest.approx(TORQUE_RESOLUTION)
    assert master.sdo[0x1001].raw == 0
    with pytest.raises(canopen.SdoAbortedError) as err:
        master.sdo[0x2A10][1].raw = 1.0
    assert err.value.code == 0x06010002  # read-only
    with pytest.raises(canopen.SdoAbortedError) as err:
        master.sdo[0x7130][1].raw = 5
    assert err.value.code == 0x06010002
    wrench.value = (-1.5, 0, 0, 0, 0, 0.25)
    link.sync()  # pre-operational: sampled (SYNC consumer), no TPDO
    assert master.sdo[0x7130][1].raw == -150 and master.sdo[0x7130][6].raw == 250
    assert master.sdo[0x6150][1].raw == 0
    assert master.sdo[0x1008].raw == "hal-hil wrist F/T sensor"


def test_values_are_those_of_the_last_sync_not_of_the_read(rig):
    link, master, wrench = rig.link, rig.master, rig.wrench
    wrench.value = (1.0,) * 6
    link.sync()
    wrench.value = (2.0,) * 6
    assert master.sdo[0x7130][1].raw == 100  # sampled at the SYNC, not at the read


# ---- TPDOs on SYNC --------------------------------------------------------------------------
def test_tpdos_on_every_sync_scaled_and_rounded(rig):
    node, link, master, wrench = rig.node, rig.link, rig.master, rig.wrench
    start(link)
    cases = [
        ((0.0, 0.0, 0.0, 0.0, 0.0, 0.0), ((0, 0, 0), (0, 0, 0))),
        ((1.234, -2.0, 9.81, 0.0016, -0.002, 1.0), ((123, -200, 981), (2, -2, 1000))),
        ((0.004, -0.006, 0.0149, 0.0004, -0.0006, -0.0), ((0, -1, 1), (0, -1, 0))),
        ((327.67, -327.67, 100.0, 32.767, -32.767, 5.0),
         ((32767, -32767, 10000), (32767, -32767, 5000))),
    ]
    for w, _ in cases:
        wrench.value = w
        link.sync()
        link.run(ticks=10)
    got = tpdos(link)
    assert got == [want for _, want in cases]
    for w, (f, t) in zip([c[0] for c in cases], got, strict=True):  # the scale, exactly
        for i in range(3):
            assert f[i] == round(w[i] / F32_FORCE) and t[i] == round(w[3 + i] / F32_TORQUE)
    assert node.samples == len(cases) and wrench.reads == len(cases)  # once per SYNC
    assert master.sdo[0x1001].raw == 0 and not link.frames_with_id(0x80 + NODE)


def test_both_tpdos_carry_the_sample_of_their_sync(rig):
    link, wrench = rig.link, rig.wrench
    start(link)
    wrench.value = (1.0, 1.0, 1.0, 0.001, 0.001, 0.001)
    link.sync()
    ids = [c for _, c, _ in link.frames]
    assert ids[-2:] == [0x180 + NODE, 0x280 + NODE]  # right after the SYNC, TPDO1 first
    assert tpdos(link) == [((100, 100, 100), (1, 1, 1))]


def test_saturation_clamps_flags_and_reports_by_emcy(rig):
    link, master, wrench = rig.link, rig.master, rig.wrench
    start(link)
    wrench.value = (400.0, 0.0, -1e9, 0.0, 40.0, 0.0)
    link.sync()
    assert tpdos(link)[-1] == ((32767, 0, -32767), (0, 32767, 0))
    emcy = link.frames_with_id(0x80 + NODE)
    assert emcy == [struct.pack("<HB5s", EMCY_SATURATED, 0x81, bytes([0b10101]))]
    status = [master.sdo[0x6150][i].raw for i in range(1, 7)]
    assert status == [0x03, 0, 0x05, 0, 0x03, 0]  # not valid + positive / negative overload
    assert master.sdo[0x1001].raw == 0x81
    link.sync()  # still saturated: no second EMCY
    assert len(link.frames_with_id(0x80 + NODE)) == 1
    wrench.value = (0.0,) * 6
    link.sync()  # back in range: the error reset
    assert link.frames_with_id(0x80 + NODE)[-1] == bytes(8)
    assert master.sdo[0x1001].raw == 0 and master.sdo[0x6150][1].raw == 0
    assert master.sdo[0x1003][0].raw == 1 and master.sdo[0x1003][1].raw & 0xFFFF == 0xFF30


def test_full_scale_edge_and_not_valid():
    wrench = Wrench()
    node = ForceTorqueNode(NODE, wrench)
    node.power_on()
    res = node.force_resolution
    wrench.value = (32767.4 * res, -32767.4 * res, 32767.5 * res, math.nan, 0, 0)
    node.sample()
    assert node.counts[:4] == [32767, -32767, 32767, 0]
    assert node.status[:4] == [0, 0, 0x03, 0x01] and node.saturated == 0b100


def test_no_tpdo_before_start_nor_when_stopped(rig):
    node, link = rig.node, rig.link
    link.sync()
    assert not tpdos(link)  # pre-operational: no PDO
    start(link)
    link.sync()
    assert len(tpdos(link)) == 1
    link.deliver(0x000, bytes([0x80, NODE]))  # back to pre-operational
    link.sync()
    link.deliver(0x000, bytes([0x02, 0]))  # stopped: SYNC ignored, SDO too
    link.sync()
    assert len(tpdos(link)) == 1 and node.samples == 3  # (the stopped SYNC not sampled)


def test_remapping_by_the_cia301_procedure(rig):
    link, master, wrench = rig.link, rig.master, rig.wrench
    sdo = master.sdo
    sdo[0x1800][1].raw = 0x80000000 | (0x180 + NODE)
    sdo[0x1A00][0].raw = 0
    sdo[0x1A00][1].raw = 0x71300310  # Fz only, then its status
    sdo[0x1A00][2].raw = 0x61500308
    sdo[0x1A00][0].raw = 2
    sdo[0x1800][1].raw = 0x180 + NODE
    with pytest.raises(canopen.SdoAbortedError) as err:
        sdo[0x1A00][1].raw = 0x71300110  # mapping while valid
    assert err.value.code == 0x08000022
    start(link)
    wrench.value = (0, 0, 500.0, 0, 0, 0)
    link.sync()
    assert link.frames_with_id(0x180 + NODE) == [struct.pack("<hB", 32767, 0x03)]


# ---- NMT, heartbeat, SYNC monitoring -----------------------------------------------------------
def test_boot_up_and_heartbeat_in_every_state(rig):
    link, master = rig.link, rig.master
    assert link.frames_with_id(0x700 + NODE) == [b"\x00"]
    master.sdo[0x1017].raw = 100
    link.run(0.25)
    start(link)
    link.run(0.1)
    link.deliver(0x000, bytes([0x02, NODE]))
    link.run(0.1)
    beats = [(t, d) for t, c, d in link.frames if c == 0x700 + NODE][1:]
    assert [d for _, d in beats] == [b"\x7f", b"\x7f", b"\x05", b"\x04"]
    assert [t for t, _ in beats][:2] == [100_000, 200_000]  # the first one period after


def test_reset_node_restores_the_defaults(rig):
    node, link, master = rig.node, rig.link, rig.master
    master.sdo[0x1017].raw = 50
    master.sdo[0x2A11][3].raw = 1.5
    link.deliver(0x000, bytes([0x81, NODE]))
    assert link.frames_with_id(0x700 + NODE)[-1] == b"\x00"
    assert master.sdo[0x1017].raw == 0 and master.sdo[0x2A11][3].raw == 0.0
    assert node.nmt.state.name == "PRE_OPERATIONAL"


def test_heartbeat_consumer_loss_is_an_emcy_and_clears_when_heard(rig):
    link, master = rig.link, rig.master
    master.sdo[0x1016][1].raw = (127 << 16) | 50
    link.deliver(0x77F, b"\x05")
    link.run(0.06)
    assert link.frames_with_id(0x80 + NODE) == [struct.pack("<HB5x", 0x8130, 0x11)]
    link.deliver(0x77F, b"\x05")
    assert link.frames_with_id(0x80 + NODE)[-1] == bytes(8)


def test_sync_monitor_warns_once(rig):
    link, master = rig.link, rig.master
    master.sdo[0x1006].raw = 10_000
    start(link)
    link.run(0.05, sync_period_us=10_000)
    assert not link.frames_with_id(0x80 + NODE)
    link.run(0.05)
    assert link.frames_with_id(0x80 + NODE) == [struct.pack("<HB5x", 0xFF10, 0)]


def test_a_sync_with_two_bytes_is_refused(rig):
    node, link = rig.node, rig.link
    start(link)
    link.deliver(0x080, b"\x01\x02")
    assert not tpdos(link) and node.samples == 0
    assert link.frames_with_id(0x80 + NODE) == [struct.pack("<HB5x", 0x8240, 0)]


# ---- tare ------------------------------------------------------------------------------------
def test_tare_now_zeroes_the_reading_and_bias_is_writable(rig):
    link, master, wrench = rig.link, rig.master, rig.wrench
    start(link)
    wrench.value = (1.0, -2.0, 3.0, 0.1, 0.2, -0.3)
    master.sdo[0x2A12].raw = 1
    assert master.sdo[0x2A12].raw == 0
    assert master.sdo[0x2A11][2].raw == pytest.approx(-2.0)
    link.sync()
    assert tpdos(link)[-1] == ((0, 0, 0), (0, 0, 0))
    master.sdo[0x2A11][1].raw = 0.0
    link.sync()
    assert tpdos(link)[-1][0] == (100, 0, 0)
    with pytest.raises(canopen.SdoAbortedError) as err:
        master.sdo[0x2A11][1].raw = math.inf
    assert err.value.code == 0x06090030


def test_node_id_is_checked():
    with pytest.raises(ValueError, match="out of range"):
        ForceTorqueNode(0, Wrench())
