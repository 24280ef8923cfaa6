"""Every bad input a user can give a command line is one line on stderr and exit 2 (issue 10):
options, configs, programs, logs, for each of the project's commands."""

from __future__ import annotations

import pytest

from hal_hil import cli as hal_hil_cli
from hal_hil.decode import cli as decode_cli
from sim_bridge import arm_demo, demo
from sim_bridge import cli as sim_cli

CASES = [
    (hal_hil_cli.main, ["run", "configs/programs/via_then.al", "--mode", "fast"],
     "hal-hil: argument --mode: invalid choice: 'fast'"),
    (hal_hil_cli.main, ["--bogus"], "hal-hil: unrecognized arguments: --bogus"),
    (hal_hil_cli.main, ["--config", "/nonexistent.yaml"], "hal-hil: /nonexistent.yaml"),
    (hal_hil_cli.main, ["run", "/nonexistent.al"], "hal-hil: cannot read /nonexistent.al"),
    (decode_cli.main, ["--node", "500", "x.log"], "hal-hil decode: argument --node: must be"),
    (decode_cli.main, ["/nonexistent.log"], "hal-hil: cannot read /nonexistent.log"),
    (sim_cli.main, ["--bogus"], "hal-sim: unrecognized arguments: --bogus"),
    (sim_cli.main, ["--config", "/nonexistent.yaml"], "hal-sim: /nonexistent.yaml"),
    (arm_demo.main, ["--bogus"], "hal-arm-demo: unrecognized arguments"),
    (demo.main, ["--bogus"], "hal-drive-demo: unrecognized arguments"),
]


@pytest.mark.parametrize(("main", "argv", "says"), CASES,
                         ids=[f"{m.__module__}:{' '.join(a)}" for m, a, _ in CASES])
def test_bad_input_is_one_line_and_exit_2(capsys, main, argv, says):
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's way out
        rc = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith(says), err
    assert "Traceback" not in err[0]
