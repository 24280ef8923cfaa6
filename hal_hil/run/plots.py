"""PNG plots of a run (matplotlib, no display needed): planned against actual position per
joint with the via and THEN times marked, tracking error, actual torque (joints whose drive
maps 0x6077), bus load over time."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, whatever the machine's display
import matplotlib.pyplot as plt

from hal_hil.run.recorder import Recorder
from hal_hil.run.summary import BusLoad
from hal_hil.runtime.program import ProgramRuntime


def _grid(n: int, title: str):
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.2 * rows + 0.6), sharex=True,
                             squeeze=False)
    fig.suptitle(title)
    return fig, [ax for row in axes for ax in row]


def _marks(ax, program: ProgramRuntime) -> None:
    for r in program.history:
        if r.started_at is None:
            continue
        for tv in r.via_times:
            ax.axvline(r.started_at - program.t0 + tv, color="0.75", lw=0.8, ls=":")
        for t in r.then_at.values():
            ax.axvline(t - program.t0, color="tab:green", lw=0.8, alpha=0.7)


def write(folder: Path, program: ProgramRuntime, recorder: Recorder, bus: BusLoad,
          units: list[str]) -> list[Path]:
    """The plots written (torque only where some joint reported it)."""
    t = recorder.times
    names = recorder.names
    written = []

    def col(rows: list[list[float]], j: int) -> list[float]:
        return [r[j] for r in rows]

    fig, axes = _grid(len(names), "planned (dashed) and actual position; vias dotted, THEN green")
    for j, ax in enumerate(axes[:len(names)]):
        ax.plot(t, col(recorder.actual, j), lw=1.2, label="actual")
        ax.plot(t, col(recorder.planned, j), lw=1.0, ls="--", label="planned")
        _marks(ax, program)
        ax.set_ylabel(f"{names[j]} [{units[j]}]", fontsize=8)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    axes[-1].set_xlabel("program time [s]")
    written.append(_save(fig, folder / "position.png"))

    fig, axes = _grid(len(names), "tracking error (actual - planned, while a device moves it)")
    for j, ax in enumerate(axes[:len(names)]):
        err = [a - p for a, p in zip(col(recorder.actual, j), col(recorder.planned, j),
                                     strict=True)]
        ax.plot(t, err, lw=1.0, color="tab:red")
        _marks(ax, program)
        ax.set_ylabel(f"{names[j]} [{units[j]}]", fontsize=8)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    written.append(_save(fig, folder / "tracking.png"))

    have = [j for j in range(len(names))
            if any(not math.isnan(x) for x in col(recorder.torque, j))]
    if have:
        fig, axes = _grid(len(have), "actual torque (0x6077 x rated torque 0x6076)")
        for ax, j in zip(axes, have, strict=False):
            ax.plot(t, col(recorder.torque, j), lw=1.0, color="tab:purple")
            _marks(ax, program)
            ax.set_ylabel(f"{names[j]} [{'N' if units[j] == 'm' else 'N m'}]", fontsize=8)
        for ax in axes[len(have):]:
            ax.set_visible(False)
        written.append(_save(fig, folder / "torque.png"))

    written.append(bus_load(folder, bus, program.t0, "program time [s]"))
    return written


def bus_load(folder: Path, bus: BusLoad, t0: float = 0.0, xlabel: str = "bus time [s]") -> Path:
    """``bus_load.png``: bits on the wire per window over what the bit rate carries."""
    fig, ax = plt.subplots(figsize=(11, 2.6))
    ax.step([s - t0 for s in bus.starts_s], [x * 100 for x in bus.load], where="post")
    ax.set_ylabel(f"bus load [%] per {bus.window_s * 1e3:g} ms")
    ax.set_xlabel(xlabel)
    return _save(fig, folder / "bus_load.png")


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
