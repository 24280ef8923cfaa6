"""Host tables meet the drive: the host's encoding is what the firmware decodes, and the
inertia segments carry the MuJoCo loading at the vias."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_model.segments import decode_inertia_table, decode_location_table
from hal_hil.dynamics import ArmModel
from hal_hil.tables import encode_inertia, encode_location
from hal_hil.trajectory import GoTable, Via, location_tables
from sim_bridge.embedded import DEFAULT_CONFIG

MJCF = DEFAULT_CONFIG.parent / "stanford_arm.xml"
NAMES = ["j1_waist", "j2_shoulder", "j3_boom", "j4_wrist_roll", "j5_wrist_pitch",
         "j6_tool_roll"]


def go() -> GoTable:
    return GoTable(start=(0.0, 0.0, 0.1, 0.0, 0.0, 0.0),
                   vias=(Via((0.3, 0.2, 0.3, 0.1, -0.2, 0.5), 500, then_tag=1),
                         Via((0.6, 0.4, 0.35, 0.2, -0.4, 1.0), 700, then_tag=2)))


def test_host_encoding_is_what_the_drive_decodes():
    tables = location_tables(go())
    arm = ArmModel(MJCF, NAMES)
    inertia = arm.inertia_tables(go().start, tables)
    for j in range(6):
        loc = decode_location_table(encode_location(tables[j]), 64)
        assert [s.then_tag for s in loc] == [1, 2]
        np.testing.assert_allclose([c for s in loc for c in s.coefficients],
                                   [c for s in tables[j] for c in s.coefficients],
                                   rtol=1e-6, atol=1e-6)
        ine = decode_inertia_table(encode_inertia(inertia[j]), 64)
        assert [int(s.control) for s in ine] == [4, 4]


def test_inertia_segments_are_the_loading_at_the_vias():
    arm = ArmModel(MJCF, NAMES)
    tables = location_tables(go())
    inertia = arm.inertia_tables(go().start, tables)
    J_end, G_end = arm.loading(go().vias[-1].positions)
    J_start, G_start = arm.loading(go().start)
    for j in range(6):
        first, last = inertia[j][0], inertia[j][-1]
        assert first.j0 == pytest.approx(J_start[j]) and first.g0 == pytest.approx(G_start[j])
        assert last.j1 + last.j0 == pytest.approx(J_end[j])
        assert last.g1 + last.g0 == pytest.approx(G_end[j])
    assert abs(G_start[1]) > 10.0  # the shoulder carries the boom
    assert J_start[1] > J_start[4] > 0.0


def test_unknown_joint_names_are_refused():
    with pytest.raises(ValueError, match="no joint named elbow"):
        ArmModel(MJCF, ["elbow"])
