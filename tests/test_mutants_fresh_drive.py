"""A fresh node: its resting point (0x2313) before any segment move is 0, and a node built
from its own EDS has that EDS's defaults (a mutation run found both unchecked)."""

from __future__ import annotations

from firmware_model import ServoNode
from sim_bridge.rigid_joint import RigidJoint
from tests.conftest import eds_with_defaults


def test_the_resting_point_of_a_fresh_node_is_0(rig):
    assert rig.master.sdo[0x2313].raw == 0.0


def test_a_node_built_from_its_own_eds_reads_that_eds_defaults(tmp_path):
    """``ServoNode(eds=...)`` replaces the profile's public EDS: its defaults are the node's."""
    eds = eds_with_defaults(tmp_path / "own.eds", {"6065": "4321"})
    node = ServoNode(3, RigidJoint(), eds=eds)
    node.power_on()
    assert node.store.value(0x6065) == 4321
    assert ServoNode(3, RigidJoint()).store.value(0x6065) != 4321
