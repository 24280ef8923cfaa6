"""The command lines' argument parser: a user's mistake is one line and exit 2.

argparse prints its usage block before the error; a user who typed a wrong option needs the
reason, and ``--help`` has the usage. Every CLI of the project (hal-hil, hal-hil decode,
hal-sim, the demos) builds its parser from this class.
"""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn


class ArgumentParser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        """``prog: message (see --help)`` on stderr, exit 2 (argparse's own status)."""
        sys.stderr.write(f"{self.prog}: {message} (see --help)\n")
        sys.exit(2)
