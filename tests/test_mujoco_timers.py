"""MuJoCo's profiling timers kept off a slow clock (hal_hil.mujoco_timers)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import pytest

from hal_hil import mujoco_timers
from sim_bridge.plant import load_model


@pytest.fixture
def fresh_timers(monkeypatch):
    monkeypatch.setattr(mujoco_timers, "_installed", [])
    previous = mujoco.get_mjcb_time()
    yield
    mujoco.set_mjcb_time(previous)


def test_a_cheap_clock_is_left_alone(fresh_timers, monkeypatch):
    monkeypatch.setattr(mujoco_timers, "clock_reads_are_slow", lambda: False)
    mujoco.set_mjcb_time(None)
    assert mujoco_timers.quiet_timers_where_clocks_are_slow() is False
    assert mujoco.get_mjcb_time() is None


def test_a_slow_clock_gives_mujoco_a_c_function_and_steps_still_work(fresh_timers,
                                                                      monkeypatch):
    monkeypatch.setattr(mujoco_timers, "clock_reads_are_slow", lambda: True)
    assert mujoco_timers.quiet_timers_where_clocks_are_slow() is True
    fn = mujoco.get_mjcb_time()
    assert fn is not None and not callable(getattr(fn, "__code__", None))  # not Python code
    model = load_model(Path(__file__).resolve().parents[1] / "configs" / "stanford_arm.xml")
    data = mujoco.MjData(model)
    for _ in range(10):
        mujoco.mj_step(model, data)
    assert data.time == pytest.approx(10 * model.opt.timestep)
    assert mujoco_timers.quiet_timers_where_clocks_are_slow() is True  # idempotent


def test_the_clock_probe_measures(monkeypatch):
    assert mujoco_timers.clock_reads_are_slow(samples=50, limit_s=-1.0) is True
    assert mujoco_timers.clock_reads_are_slow(samples=50, limit_s=1.0) is False
