"""The drive's steady-CSP shortcut (``Drive._step_csp_steady``) against its general tick, over
random command sequences: two identical drives on identical joints, one allowed the shortcut and
one forced through the general path every tick, must give identical outputs on every tick
(torque, set point, following error, statusword, position). One code path per behaviour is the
aim (issue 11); while the shortcut exists, this is what keeps it honest."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import make_rig

# per SYNC: a target step (rad), and maybe one of: a controlword rewrite, a halt and release,
# a torque offset, nothing
events = st.lists(
    st.tuples(st.floats(-0.004, 0.004),
              st.sampled_from([None, "rewrite", "halt", "release", "offset"])),
    min_size=5, max_size=25)


def outputs(d) -> tuple:
    return (d.torque, d.set_point, d.following_error, d.statusword, d.position, d.velocity,
            d.target_reached, d.internal_limit)


def compare(seq, gravity: float) -> int:
    """Run both drives through ``seq``, asserting equal outputs on every tick; the number
    of ticks the first one took the shortcut."""
    fast, slow = (make_rig(gravity=gravity, pendulum=False) for _ in range(2))
    for rig in (fast, slow):
        rig.enable(mode=8)
    cpu = fast.drive.params.counts_per_unit
    target = 0.0
    took_shortcut = 0
    for step, event in seq:
        target += step
        for rig in (fast, slow):
            rig.master.sdo[0x607A].raw = round(target * cpu)
            if event == "rewrite":
                rig.master.sdo[0x6040].raw = 0x0F
            elif event == "halt":
                rig.master.sdo[0x6040].raw = 0x010F
            elif event == "release":
                rig.master.sdo[0x6040].raw = 0x000F
            elif event == "offset":
                rig.master.sdo[0x60B2].raw = 100
            rig.link.sync()
        for _ in range(10):  # one 10 ms SYNC period
            took_shortcut += fast.drive._fast
            slow.drive._fast = False
            fast.run(ticks=1)
            slow.run(ticks=1)
            assert outputs(fast.drive) == outputs(slow.drive)
    return took_shortcut


@settings(max_examples=25, deadline=None)
@given(seq=events, gravity=st.floats(0.0, 4.0))
def test_the_shortcut_gives_what_the_general_path_gives(seq, gravity):
    compare(seq, gravity)


def test_the_comparison_covers_the_shortcut():
    """(A random sequence may halt at once and never reach steady CSP, so coverage is
    asserted on one that moves, with every kind of event on the way.)"""
    seq = [(0.002, None), (0.002, "rewrite"), (0.002, "offset"), (0.0, "halt"),
           (0.001, "release"), (0.002, None), (-0.003, None)]
    assert compare(seq, 2.0) > 30
