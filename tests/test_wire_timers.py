"""The wire's timers (``sim_bridge/wire_timers.py``): periodic timers as one self-rescheduling
object (issue 11) fire when and in the order the closures they replaced did."""

from __future__ import annotations

from sim_bridge.inproc_bus import VirtualCanChannel


def test_periodic_timers_fire_on_their_period_in_the_order_each_firing_was_set():
    wire = VirtualCanChannel("t-timers")
    fired: list[tuple[str, int]] = []
    wire.call_every(300, lambda: fired.append(("a", wire.now_ns)))
    wire.call_every(200, lambda: fired.append(("b", wire.now_ns)), start_ns=100)
    wire.call_at(600, lambda: fired.append(("c", wire.now_ns)))
    wire.run_until(900)
    # at 600: c was set first, a's firing there at 300 (each sets its next when it fires)
    assert fired == [("b", 100), ("a", 300), ("b", 300), ("b", 500), ("c", 600), ("a", 600),
                     ("b", 700), ("a", 900), ("b", 900)]


def test_a_periodic_timer_cancelled_from_its_own_call_stops():
    wire = VirtualCanChannel("t-timers-cancel")
    times: list[int] = []

    def tick() -> None:
        times.append(wire.now_ns)
        if len(times) == 3:
            cancel()

    cancel = wire.call_every(1000, tick)
    wire.run_until(10_000)
    assert times == [1000, 2000, 3000]
