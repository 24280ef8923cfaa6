"""vcan tier: our candump logs are can-utils' own. A log of the embedded default (virtual
time) played onto vcan0 by can-utils' canplayer comes back, frame for frame, in what candump
captures."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import can
import pytest

from tests.vcan.guest import CANDUMP, ROOT, skip_module_unless_vcan0

pytestmark = pytest.mark.vcan

skip_module_unless_vcan0()


def test_canplayer_plays_our_log_as_candump_records_it(tmp_path):
    run = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "hal_hil.cli", "--out", str(run), "--no-plots"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = (run / "candump.log").read_text().splitlines()
    first = [ln for ln in lines if float(ln.split()[0].strip("()")) < 0.6]  # boot, config
    played = tmp_path / "played.log"
    played.write_text("\n".join(first) + "\n")
    capture = tmp_path / "captured.log"
    with capture.open("w") as out:
        candump = subprocess.Popen(CANDUMP, stdout=out)
    time.sleep(0.3)
    try:
        subprocess.run(["canplayer", "-I", str(played)], check=True, timeout=60)
        time.sleep(0.5)
    finally:
        candump.send_signal(signal.SIGINT)
        candump.wait(timeout=5)
    want = [(m.arbitration_id, bytes(m.data)) for m in can.CanutilsLogReader(str(played))]
    got = [(m.arbitration_id, bytes(m.data)) for m in can.CanutilsLogReader(str(capture))]
    assert len(want) > 200 and got == want
