"""Run folders for the jobs that run no program (``hal-sim``, ``hal-arm-demo``,
``hal-drive-demo``): the same folder as a program run's (docs/run-folder.md), holding the
job's ``candump.log``, a ``summary.json`` / ``summary.txt`` of what it did (its own facts, then
the EMCYs and bus load read back from the log) and ``bus_load.png``.

The job writes the log itself (its bus's candump writer) into ``folder / LOG_NAME``; ``finish``
reads it back, so a summary is reproducible from the folder it sits in.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from hal_hil.run import folder as run_folder
from hal_hil.run import summary as run_summary

LOG_NAME = run_folder.LOG_NAME


def start(out: Path | None, job: str, root: Path = Path("runs")) -> Path:
    """The job's folder: ``out`` if given, else ``runs/<job>-<timestamp>/``; created."""
    return run_folder.make(out, Path(job), root)


def finish(folder: Path, job: str, *, exit_status: int, bitrate: int, facts: dict,
           wall_s: float, simulated_s: float | None = None, plots: bool = True,
           copy_log_to: str | Path | None = None) -> dict:
    """Summarise the job from its facts and its log; write the summary (and the bus-load
    plot unless ``plots`` is false); copy the log to ``copy_log_to`` (a ``--candump FILE``)
    if given. Returns the summary."""
    bus = run_summary.read_log(folder / LOG_NAME, bitrate)
    s = {
        "job": job, "exit_status": exit_status, **facts, "emcy": bus.emcy, "bus": bus.as_dict(),
        "wall_s": round(wall_s, 3),
        "simulated_s": None if simulated_s is None else round(simulated_s, 6),
        "real_time_factor": round(simulated_s / wall_s, 2) if simulated_s and wall_s else None,
    }
    run_summary.write(folder, s, text)
    if plots and bus.load:
        from hal_hil.run import plots as run_plots  # matplotlib: seconds to import

        run_plots.bus_load(folder, bus)
    if copy_log_to:
        shutil.copyfile(folder / LOG_NAME, copy_log_to)
    return s


def text(s: dict) -> str:
    """A short reading for a person: the job's own facts, then the bus."""
    skip = {"job", "exit_status", "emcy", "bus", "wall_s", "simulated_s", "real_time_factor"}
    lines = [f"{s['job']}: exit {s['exit_status']}"]
    for key, value in s.items():
        if key not in skip:
            shown = value if isinstance(value, str | int | float) else json.dumps(value)
            lines.append(f"{key}: {shown}")
    lines.extend(run_summary.bus_lines(s))
    rtf = s["real_time_factor"]
    lines.append(f"wall {s['wall_s']:.2f} s" + (f", simulated {s['simulated_s']:.2f} s"
                                                 if s["simulated_s"] is not None else "")
                 + (f" ({rtf}x real time)" if rtf else ""))
    return "\n".join(lines) + "\n"
