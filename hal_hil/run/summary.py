"""What a run did, as JSON (for programs) and a short text (for people).

Everything comes from what the host saw (the program's log of moves, THEN blocks and monitors;
the recorder's samples) and from the run's own candump log (EMCYs, bus load): a summary is
reproducible from the folder it sits in. Times are program time (s since the program began)
unless named ``bus_s`` (the log's timestamps; ``program_t0_bus_s`` maps one onto the other).
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can

from hal_hil.can_timing import frame_bits
from hal_hil.joint_drivers import status_text
from hal_hil.run.recorder import Recorder
from hal_hil.runtime.program import ProgramRuntime

LOAD_WINDOW_S = 0.1


@dataclass
class BusLoad:
    """Load per window (bits on the wire, stuffing included, over what the bit rate carries)."""

    window_s: float
    starts_s: list[float] = field(default_factory=list)  # bus time of each window
    load: list[float] = field(default_factory=list)
    frames: int = 0
    emcy: list[dict] = field(default_factory=list)

    @property
    def mean(self) -> float:
        return sum(self.load) / len(self.load) if self.load else 0.0

    @property
    def peak(self) -> float:
        return max(self.load, default=0.0)

    def as_dict(self) -> dict:
        """The summary's ``bus`` entry."""
        return {"frames": self.frames, "mean_load": round(self.mean, 4),
                "peak_load": round(self.peak, 4), "window_s": self.window_s}


def read_log(path: Path, bitrate: int, window_s: float = LOAD_WINDOW_S) -> BusLoad:
    """Bus load per window and the EMCYs, from a candump -L log (python-can's reader)."""
    out = BusLoad(window_s)
    bits: dict[int, int] = {}
    for msg in can.CanutilsLogReader(str(path)):
        if msg.is_error_frame:
            continue
        out.frames += 1
        data = bytes(msg.data)
        w = int(msg.timestamp // window_s)
        bits[w] = bits.get(w, 0) + frame_bits(msg.arbitration_id, data, msg.is_extended_id,
                                              msg.is_remote_frame)
        if 0x081 <= msg.arbitration_id <= 0x0FF and len(data) == 8:
            code, reg = struct.unpack_from("<HB", data)
            out.emcy.append({"bus_s": round(msg.timestamp, 6), "node": msg.arbitration_id - 0x80,
                             "code": f"0x{code:04X}", "error_register": f"0x{reg:02X}"})
    if bits:
        for w in range(min(bits), max(bits) + 1):
            out.starts_s.append(w * window_s)
            out.load.append(bits.get(w, 0) / (bitrate * window_s))
    return out


def summarise(program: ProgramRuntime, recorder: Recorder, bus: BusLoad, *, source: str,
              config: str, exit_status: int, wall_s: float, virtual_s: float | None) -> dict:
    moves = []
    for r in program.history:
        moves.append({
            "group": r.group, "start_sync": r.device.start_sync,
            "started_s": None if r.started_at is None else round(r.started_at - program.t0, 6),
            "duration_s": round(r.via_times[-1], 6) if r.via_times else 0.0,
            "status": {n: status_text(b) for n, b in r.device.status().items()},
            "stopped_by": r.device.stopped_by,
            "then": {str(i + 1): round(t - program.t0, 6) for i, t in sorted(r.then_at.items())},
        })
    monitors = [{"t_s": round(t, 6), "text": text} for t, kind, text in program.log
                if kind == "monitor"]
    printed = [{"t_s": round(t, 6), "text": text} for t, kind, text in program.log
               if kind == "print"]
    sim_s = recorder.times[-1] if recorder.times else 0.0
    return {
        "program": source, "config": config, "exit_status": exit_status,
        "failures": list(program.failures), "moves": moves, "monitors": monitors,
        "printed": printed,
        "tracking_error": {n: {k: (round(v, 9) if isinstance(v, float) else v)
                               for k, v in e.items()} for n, e in recorder.tracking().items()},
        "emcy": bus.emcy,
        "bus": bus.as_dict(),
        "program_t0_bus_s": round(program.t0, 6), "program_s": round(sim_s, 6),
        "wall_s": round(wall_s, 3),
        "real_time_factor": round(virtual_s / wall_s, 2) if virtual_s and wall_s else None,
        "instructions": program.interp.executed,
    }


def text(summary: dict) -> str:
    """A short reading for a person."""
    lines = [f"program {summary['program']}: exit {summary['exit_status']}"
             + (f", failed: {'; '.join(summary['failures'])}" if summary["failures"] else "")]
    for m in summary["moves"]:
        st = ", ".join(f"{n} {s}" for n, s in m["status"].items())
        then = "".join(f"; THEN {k} at {v:.3f} s" for k, v in m["then"].items())
        lines.append(f"MOVE {m['group']} at {m['started_s']} s for {m['duration_s']:g} s: {st}"
                     + (f" ({m['stopped_by']})" if m["stopped_by"] else "") + then)
    for m in summary["monitors"]:
        lines.append(f"{m['t_s']:.3f} s {m['text']}")
    worst = summary["tracking_error"]
    if worst:
        lines.append("tracking error, worst (rms): " + ", ".join(
            f"{n} {e['max']:.2e} ({e['rms']:.1e})" for n, e in worst.items() if e["samples"]))
    lines.extend(bus_lines(summary))
    rtf = summary["real_time_factor"]
    lines.append(f"{summary['program_s']:.2f} s of program in {summary['wall_s']:.2f} s wall"
                 + (f" ({rtf}x real time)" if rtf else "")
                 + f", {summary['instructions']} instructions")
    return "\n".join(lines) + "\n"


def bus_lines(summary: dict) -> list[str]:
    """The EMCY and bus-load lines of a summary's text (a program run's or a job's)."""
    b = summary["bus"]
    return [f"EMCY: {len(summary['emcy'])}" + "".join(
                f"; node {e['node']} {e['code']} at {e['bus_s']:.3f} s"
                for e in summary["emcy"][:5]),
            f"bus: {b['frames']} frames, load mean {b['mean_load']:.1%}, peak "
            f"{b['peak_load']:.1%} per {b['window_s'] * 1e3:g} ms"]


def write(folder: Path, summary: dict, render: Callable[[dict], str] = text) -> None:
    """``summary.json``, and ``summary.txt`` as ``render`` reads it for a person."""
    (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (folder / "summary.txt").write_text(render(summary))
