"""A drive profile's dictionary built from a public EDS plus an internal one
(firmware_model/drive_profile.py): internal objects whose defaults name the node id are parsed
per node, node-independent ones are copied into the new dictionary (not into a copy of the
internal one), and the lookup of an unknown profile lists the known ones."""

from __future__ import annotations

import re
from dataclasses import replace

import pytest

from firmware_model import DEFAULT_EDS, PLAIN_EDS, PLAIN_PROFILE
from firmware_model.drive_profile import profile_named


def without(eds_text: str, index: int) -> str:
    """The EDS with object ``index`` (its section and its sub-index sections) left out."""
    out, skip = [], False
    for line in eds_text.splitlines():
        m = re.match(r"^\[([0-9A-Fa-f]{4})(sub[0-9A-Fa-f]+)?\]$", line.strip())
        if m:
            skip = int(m.group(1), 16) == index
        elif line.startswith("["):
            skip = False
        if not skip:
            out.append(line)
    return "\n".join(out) + "\n"


def test_an_internal_object_with_a_node_id_default_is_parsed_for_each_node(tmp_path):
    public = tmp_path / "public.eds"
    public.write_text(without(PLAIN_EDS.read_text(), 0x1800))
    profile = replace(PLAIN_PROFILE, eds=public, internal_eds=DEFAULT_EDS)
    for node_id in (5, 6):
        od, hidden = profile.object_dictionary(node_id)
        assert 0x1800 in hidden
        assert od[0x1800][1].default == 0x180 + node_id
        assert od[0x2100].parent is od  # a node-independent one, copied into this dictionary
    od5, _ = profile.object_dictionary(5)
    od6, _ = profile.object_dictionary(6)
    assert od5[0x2500] is not od6[0x2500]  # each node its own objects


def test_the_shipped_plain_profile_hides_the_internal_objects_and_keeps_them_in_place():
    od, hidden = PLAIN_PROFILE.object_dictionary(3)
    assert {0x2100, 0x2200, 0x2300, 0x2500, 0x2700} <= hidden
    assert not hidden & {0x1000, 0x6040, 0x6041, 0x607A}
    assert od[0x2100].parent is od


def test_an_unknown_profile_names_the_known_ones():
    with pytest.raises(KeyError, match=r"unknown drive profile 'x' \(known: full, plain\)"):
        profile_named("x")
