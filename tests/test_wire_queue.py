"""The wire's pending frames (``sim_bridge/wire_queue.py``, issue 11: two heaps instead of a
scan of every pending frame per arbitration) against arbitration as its definition states it:
the next transmission starts at max(bus free, earliest ready), and of the frames ready by then
the lowest (id, order of submission) wins."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from sim_bridge.wire_queue import PendingFrames


def reference_winner(frames: list[tuple], free: int) -> tuple[tuple, int]:
    start = max(free, min(p[0] for p in frames))
    return min((p for p in frames if p[0] <= start), key=lambda p: (p[1], p[2])), start


# a step: submit frames (id, ready time ahead of the clock) or put one on the wire
submits = st.lists(st.tuples(st.integers(0, 0x7FF), st.sampled_from([0, 0, 0, 1, 50, 400])),
                   min_size=1, max_size=4)
steps = st.lists(st.one_of(submits, st.just("wire"), st.integers(0, 300)), max_size=60)


@settings(max_examples=400)
@given(steps, st.integers(40, 130))
def test_the_winner_and_its_start_are_the_definitions(script, duration):
    queue, model = PendingFrames(), []
    now = free = seq = 0
    for step in script:
        if step == "wire":
            if not model:
                continue
            expected = reference_winner(model, free)
            assert queue.winner(free) == expected
            p, start = expected
            queue.take(p)
            model.remove(p)
            free = start + duration
            now = max(now, free)
        elif isinstance(step, int):  # a timer: time passes while the bus may be idle
            now += step
        else:
            for can_id, ahead in step:
                seq += 1
                p = (now + ahead, can_id, seq, duration, None, None, None)
                queue.push(p, free)
                model.append(p)
        assert len(queue) == len(model) and bool(queue) == bool(model)
        assert sorted(queue) == sorted(model)


@given(st.lists(st.tuples(st.integers(0, 0x7FF), st.integers(0, 500)), max_size=30),
       st.integers(0, 500), st.integers(0, 0x7FF))
def test_removing_frames_keeps_the_rest_in_arbitration_order(frames, free, cut):
    queue = PendingFrames()
    pending = [(ready, can_id, seq, 1, None, None, None)
               for seq, (can_id, ready) in enumerate(frames)]
    for p in pending:
        queue.push(p, free // 2)
    if pending:
        queue.winner(free)  # some frames move to the ready heap first
    gone = queue.remove_if(lambda p: p[1] >= cut)
    kept = [p for p in pending if p[1] < cut]
    assert gone == len(pending) - len(kept)
    assert sorted(queue) == sorted(kept)
    if kept:
        assert queue.winner(free) == reference_winner(kept, free)


def test_a_winner_not_on_top_is_taken_all_the_same():
    """The error-passive path picks a winner by its own rule (suspend transmission)."""
    queue = PendingFrames()
    a, b = (0, 0x100, 1, 1, None, None, None), (0, 0x200, 2, 1, None, None, None)
    queue.push(a, 0)
    queue.push(b, 0)
    assert queue.winner(10) == (a, 10)
    queue.take(b)
    assert list(queue) == [a]
