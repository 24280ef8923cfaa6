"""The object map as data (firmware_model/object_map.py): the node binds exactly what the
table says (every read a getter, every write its action, commands not replayed), the EDS the
generator writes from the same table has every object the node binds, and a stored
(commissioned) value acts after every reset node, while a command object cannot be stored."""

from __future__ import annotations

import canopen
import pytest

from firmware_model import DEFAULT_EDS, PLAIN_PROFILE, ServoNode, object_map
from firmware_model.drive_profile import FULL_PROFILE
from sim_bridge.rigid_joint import RigidJoint
from tests.conftest import make_rig


def test_the_node_binds_what_the_table_says_and_nothing_else():
    node = ServoNode(3, RigidJoint())
    store = node.store
    for obj in object_map.objects():
        for sub, entry in obj.entries():
            assert ((obj.index, sub) in store._getters) == (entry.read is not None), \
                (hex(obj.index), sub)
        bound = obj.index in store._handlers
        assert bound == (obj.write is not None), hex(obj.index)
        replayed = obj.index in store._config
        assert replayed == (obj.write is not None and not obj.command and obj.write != "pdo"), \
            hex(obj.index)
    assert set(store._handlers) == {o.index for o in object_map.objects() if o.write}
    assert {i for i, _ in store._getters} == {o.index for o in object_map.objects()
                                              if any(e.read for _, e in o.entries())}


@pytest.mark.parametrize("profile", [FULL_PROFILE, PLAIN_PROFILE])
def test_the_eds_has_every_object_of_its_variant_with_the_tables_types(profile):
    variant = object_map.FULL if profile is FULL_PROFILE else object_map.PLAIN
    od = canopen.import_od(str(profile.eds), 1)
    present = sorted(i for i in od if i >= 0x1000)  # (below: the dummy data types)
    assert present == [o.index for o in object_map.objects(variant)]
    for obj in object_map.objects(variant):
        for sub, entry in obj.entries():
            var = od[obj.index] if obj.kind == "var" else od[obj.index][sub]
            assert var.data_type == entry.dtype, (hex(obj.index), sub)
            assert var.pdo_mappable == entry.pdo, (hex(obj.index), sub)
    assert od[0x6502].default == object_map.supported_modes_mask(profile.modes)


def test_every_command_object_is_refused_in_a_stored_commissioning():
    commands = [o.index for o in object_map.objects() if o.command]
    assert {0x6040, 0x2100, 0x2200, 0x2300, 0x2700, 0x1003} <= set(commands)
    for index in commands:
        with pytest.raises(ValueError, match=f"0x{index:04X} is a command object"):
            ServoNode(3, RigidJoint(), stored={(index, 0): 0})


def test_a_stored_mode_and_target_act_after_boot_and_after_every_reset_node():
    rig = make_rig(stored={(0x6060, 0): 8, (0x607A, 0): 12345, (0x6081, 0): 500000})
    assert rig.master.sdo[0x6061].raw == 8  # the stored mode is active, not just its value
    assert rig.drive.target_position == pytest.approx(12345 / 1e6)
    rig.master.sdo[0x6060].raw = 1
    rig.run(ticks=1)
    assert rig.master.sdo[0x6061].raw == 1
    rig.link.deliver(0x000, bytes([0x81, rig.node.id]))  # reset node
    rig.run(ticks=1)
    assert rig.master.sdo[0x6061].raw == 8
    assert rig.drive.params.profile_velocity == pytest.approx(0.5)
    assert rig.master.sdo[0x6041].raw & 0x4F == 0x40  # and Switch on disabled, as after boot


def test_the_committed_eds_is_the_one_the_node_loads():
    assert FULL_PROFILE.eds == DEFAULT_EDS
