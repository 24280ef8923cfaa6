"""EDS files parsed once per process (hal_hil/drives.py ``load_dictionary``, used by the node's
drive profiles and the host's master): each copy must be, object by object and attribute by
attribute, what a fresh ``canopen.import_od(eds, node_id)`` gives, its own (changing one node's
dictionary changes no other's), and a rewritten file must be parsed again."""

from __future__ import annotations

from typing import Any

import canopen
import pytest
from canopen.objectdictionary import ODVariable

from firmware_model import DEFAULT_EDS, PLAIN_EDS, PLAIN_PROFILE
from hal_hil.drives import load_dictionary

NODE_IDS = (1, 2, 3, 6, 64, 127)


def _plain(value: Any) -> Any:
    """A value comparable by ``==``: an object without its own equality (canopen's
    DeviceInformation) as its type and attributes."""
    if hasattr(value, "__dict__") and type(value).__eq__ is object.__eq__:
        return type(value), {k: _plain(v) for k, v in vars(value).items()}
    return value


def _attrs(obj: Any) -> dict[str, Any]:
    """An object's attributes but its links to its container and its members."""
    return {k: _plain(v) for k, v in vars(obj).items()
            if k not in ("parent", "subindices", "names", "indices")}


def assert_same_dictionary(got: canopen.ObjectDictionary,
                           want: canopen.ObjectDictionary) -> None:
    assert _attrs(got) == _attrs(want)
    assert list(got.indices) == list(want.indices)  # (the same order too)
    assert list(got.names) == list(want.names)
    for index, w in want.indices.items():
        g = got.indices[index]
        assert type(g) is type(w), hex(index)
        assert g.parent is got and got.names[g.name] is g
        assert _attrs(g) == _attrs(w), hex(index)
        if isinstance(w, ODVariable):
            continue
        assert list(g.subindices) == list(w.subindices), hex(index)
        assert list(g.names) == list(w.names), hex(index)
        for sub, wv in w.subindices.items():
            gv = g.subindices[sub]
            assert gv.parent is g and g.names[gv.name] is gv
            assert _attrs(gv) == _attrs(wv), f"0x{index:04X}:{sub:02X}"


@pytest.mark.parametrize("eds", [DEFAULT_EDS, PLAIN_EDS], ids=["full", "plain"])
@pytest.mark.parametrize("node_id", NODE_IDS)
def test_a_copy_equals_a_fresh_parse_for_its_node(eds, node_id):
    assert_same_dictionary(load_dictionary(eds, node_id), canopen.import_od(str(eds), node_id))


def test_the_node_id_defaults_are_this_nodes():
    od = load_dictionary(DEFAULT_EDS, 9)
    assert od[0x1014].default == 0x80 + 9 and od[0x1014].relative
    assert od[0x1800][1].default == 0x180 + 9
    assert od[0x1400][1].default == 0x200 + 9


def test_each_copy_is_its_own():
    a, b = load_dictionary(DEFAULT_EDS, 5), load_dictionary(DEFAULT_EDS, 5)
    assert a is not b and a[0x1800] is not b[0x1800] and a[0x1800][1] is not b[0x1800][1]
    a[0x6060].default = 8
    a[0x1800][1].value_descriptions[1] = "x"
    assert b[0x6060].default == 0 and 1 not in b[0x1800][1].value_descriptions
    assert load_dictionary(DEFAULT_EDS, 5)[0x6060].default == 0


def test_a_rewritten_file_is_parsed_again(tmp_path):
    eds = tmp_path / "drive.eds"
    text = PLAIN_EDS.read_text()
    eds.write_text(text)
    assert load_dictionary(eds, 4)[0x1008].default == "plain CiA 402 drive"
    eds.write_text(text.replace("plain CiA 402 drive", "another drive, longer name"))
    assert load_dictionary(eds, 4)[0x1008].default == "another drive, longer name"


def test_the_plain_profile_equals_its_files_parsed_for_the_node():
    """The plain profile: its public EDS, then the full EDS's objects it lacks, each parsed
    for the node (as before: a per-node parse of the internal EDS)."""
    for node_id in (2, 6):
        od, hidden = PLAIN_PROFILE.object_dictionary(node_id)
        want = canopen.import_od(str(PLAIN_EDS), node_id)
        internal = canopen.import_od(str(DEFAULT_EDS), node_id)
        for index in internal:
            if index not in want:
                want.add_object(internal[index])
        assert hidden == frozenset(internal.indices.keys() - canopen.import_od(
            str(PLAIN_EDS), node_id).indices.keys())
        assert_same_dictionary(od, want)
