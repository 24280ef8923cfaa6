"""A fresh node's resting point (0x2313) before any segment move: 0 (a mutation run found it
unchecked)."""

from __future__ import annotations


def test_the_resting_point_of_a_fresh_node_is_0(rig):
    assert rig.master.sdo[0x2313].raw == 0.0
