"""The command lines' argument parser: a mistake is one line naming the value and what is allowed, exit status 2.

argparse prints its usage block before an error; here a mistake is one line
(``sph4-plot-envelope: error: --dpi 0: dpi = 0 must be an integer >= 1 (see --help)``), with ``--help`` for the
rest. The env package's own command lines (``python -m sph4_env.planner``, ``python -m sph4_env.singular``) and the
commands over it (``agents.commands``) use it; :mod:`agents.support.cli` adds the guard the training and evaluation
commands run under.
"""

from __future__ import annotations

import argparse
from typing import NoReturn

__all__ = ["EXIT_USAGE", "ArgumentParser"]

#: Exit status of a user's mistake (argparse's).
EXIT_USAGE = 2


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose :meth:`error` prints one line (no usage block) and exits with 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")
