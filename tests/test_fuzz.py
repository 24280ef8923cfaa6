"""Random frames into the embedded rack (sim_bridge/fuzz.py; bench/fuzz_rack.py runs a
million): nothing escapes, no frame costs unbounded work, reset node recovers every drive."""

from __future__ import annotations

import pytest

from sim_bridge.fuzz import fuzz


@pytest.mark.parametrize("seed", [1, 2])
def test_random_frames_leave_a_rack_that_reset_node_recovers(seed):
    r = fuzz(2500, seed=seed)
    assert r.errors == []  # (a refused SDO request that changed the store is one)
    assert r.not_recovered == []
    assert r.sdo_refused > 100  # refusals were made and each checked
    assert r.slowest_s < 1.0, r.slowest_frame  # bounded work per frame (0x1006 et al.)
    assert r.bus_s > 1.0  # the frames spanned bus time (SYNCs, resets, free-running)
