"""The node as it is built and reset (firmware_model/node.py, pdo.py): its id range, the scale
of 0x6077, the error register and the heartbeat consumer after a reset node, a disabled
synchronous TPDO, the PDO engine's version that routing keys on. A mutation run found each
unchecked."""

from __future__ import annotations

import pytest

from firmware_model import ServoNode
from sim_bridge.rigid_joint import RigidJoint
from tests.conftest import NODE_ID, emcys, make_rig, sent
from tests.test_mutants_pdo import DISABLED, operational

RESET_NODE = bytes([0x81, NODE_ID])


@pytest.mark.parametrize("node_id", [0, 128, -1])
def test_a_node_id_outside_1_to_127_is_refused_by_name(node_id):
    with pytest.raises(ValueError, match=r"node id -?\d+ out of range 1\.\.127"):
        ServoNode(node_id, RigidJoint())


@pytest.mark.parametrize("node_id", [1, 127])
def test_node_ids_1_and_127_are_taken(node_id):
    assert ServoNode(node_id, RigidJoint()).id == node_id


def test_actual_torque_is_in_thousandths_of_the_rated_torque():
    rig = make_rig(gravity=8.0, pendulum=False)  # a constant load to hold
    rig.master.sdo[0x6065].raw = 2**31 - 1
    rig.enable(mode=1)
    rig.run(0.5)
    d = rig.drive
    rated = d.params.rated_torque
    assert rig.master.sdo[0x6076].raw == round(rated * 1000)  # mN m
    per_mille = d.torque / rated * 1000.0
    assert abs(per_mille) > 700  # (large enough that 0.1 % of it is a count)
    assert rig.master.sdo[0x6077].raw == round(per_mille)


def test_the_error_register_is_0_after_a_reset_node(rig):
    rig.drive.raise_fault(0x5000)
    rig.run(0.1)
    assert rig.master.sdo[0x1001].raw != 0
    rig.link.deliver(0x000, RESET_NODE)
    rig.run(ticks=2)
    assert rig.master.sdo[0x1001].raw == 0


def test_a_stored_heartbeat_watch_is_kept_by_a_reset_node():
    watch = (1 << 16) | 50  # node 1's heartbeat, 50 ms
    rig = make_rig(stored={(0x1016, 1): watch})
    master = rig.master
    rig.link.deliver(0x000, RESET_NODE)
    rig.run(ticks=2)
    assert master.sdo[0x1016][1].raw == watch
    k = len(rig.link.frames)
    for _ in range(3):
        rig.link.deliver(0x701, bytes([0x05]))
        rig.run(0.02)
    rig.run(0.2)  # node 1 falls silent
    assert 0x8130 in [code for code, _ in emcys(rig, k)]


def test_a_disabled_synchronous_tpdo_is_not_sent_on_sync(rig):
    sdo = rig.master.sdo
    sdo[0x1800][2].raw = 1  # synchronous, every SYNC
    cob = sdo[0x1800][1].raw & 0x7FF
    sdo[0x1800][1].raw = DISABLED | cob
    operational(rig)
    k = len(rig.link.frames)
    rig.link.sync()
    rig.run(ticks=1)
    assert sent(rig, cob, k) == []
    sdo[0x1800][1].raw = cob  # valid again: sent
    rig.link.sync()
    rig.run(ticks=1)
    assert len(sent(rig, cob, k)) == 1


def test_the_pdo_version_grows_with_every_recompilation(rig):
    """The rack keys its frame routing on the sum of the nodes' versions: each remapping
    must give a new, larger one."""
    pdo = rig.node.pdo
    seen = [pdo.version]
    sdo = rig.master.sdo
    cob = sdo[0x1400][1].raw & 0x7FF
    for _ in range(3):
        sdo[0x1400][1].raw = DISABLED | cob
        sdo[0x1400][1].raw = cob
        pdo.compile()
        seen.append(pdo.version)
    assert seen == sorted(set(seen)) and len(seen) == 4
