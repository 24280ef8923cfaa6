"""The arm demo's bus, frame for frame, against the log it wrote before the firmware was
restructured by mode (issue 11): a refactor of the drive or the node must not change a byte on
the wire. If a change is meant to alter the wire, regenerate the golden file with
``python -m sim_bridge.arm_demo --duration 1.0 --candump tests/golden/arm_demo_1s.log --no-plots``
and say why in the commit."""

from __future__ import annotations

from pathlib import Path

from sim_bridge.arm_demo import main as arm_main

GOLDEN = Path(__file__).parent / "golden" / "arm_demo_1s.log"


def test_the_arm_demo_puts_the_golden_frames_on_the_wire(tmp_path):
    log = tmp_path / "arm.log"
    assert arm_main(["--duration", "1.0", "--candump", str(log), "--out", str(tmp_path / "run"),
                     "--no-plots"]) == 0
    got, want = log.read_text().splitlines(), GOLDEN.read_text().splitlines()
    if got != want:
        i = next((i for i, (a, b) in enumerate(zip(got, want, strict=False)) if a != b),
                 min(len(got), len(want)))
        line = lambda lines: lines[i] if i < len(lines) else "(end of log)"  # noqa: E731
        raise AssertionError(f"line {i + 1} differs: got {line(got)!r}, golden {line(want)!r}")
