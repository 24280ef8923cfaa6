"""Writes the node's object map takes or refuses (firmware_model/node.py ``_bind``): the
heartbeat producer's first beat one period after 0x1017 is written; 0x1016's duplicate check on
node ids as CiA 301 places them (bits 16-22), unused entries left out; 0x6060 during a segment
move. A mutation run found each unchecked."""

from __future__ import annotations

from tests.conftest import NODE_ID, sent, ticks_until
from tests.test_mutants_drive_edges import segment_move
from tests.test_mutants_node_objects import entry


def test_the_first_heartbeat_comes_one_period_after_0x1017_is_written(rig):
    k = len(rig.link.frames)
    rig.master.sdo[0x1017].raw = 20
    heard = ticks_until(rig, lambda: sent(rig, 0x700 + NODE_ID, k))
    assert 19 <= heard <= 21  # not at once


def test_nodes_2_and_3_may_both_be_watched(rig):
    rig.master.sdo[0x1016][1].raw = entry(2, 100)
    rig.master.sdo[0x1016][2].raw = entry(3, 100)
    assert rig.node.hb_consumer.times_us == {2: 100_000, 3: 100_000}


def test_two_entries_for_node_0_are_both_unused_not_a_duplicate(rig):
    rig.master.sdo[0x1016][1].raw = entry(0, 100)
    rig.master.sdo[0x1016][2].raw = entry(0, 300)
    assert rig.node.hb_consumer.times_us == {}


def test_node_1_watched_twice_is_refused(rig):
    rig.master.sdo[0x1016][1].raw = entry(1, 100)
    assert rig.abort_code(0x1016, 2, entry(1, 200)) == 0x06040043


def test_the_mode_may_be_written_again_but_not_changed_during_a_segment_move():
    rig, d = segment_move()
    rig.master.sdo[0x6060].raw = -1  # the mode it is in: taken
    assert rig.abort_code(0x6060, None, 1) == 0x08000022  # another: refused, state
    rig.run(ticks=2)
    assert d.segments.follower is not None and d.mode == -1
