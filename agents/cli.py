"""What the command lines (``agents.commands``) share: an argument parser whose errors are one line, and the guard
that turns a user's mistake (:class:`~agents.errors.UserError`) into that line and exit status 2.

argparse prints its usage block before an error; here a mistake is one line naming the value and what is
allowed (``sph4-train: error: config key ppo.gamma = 1.5 is outside the allowed range [0, 1]``), with
``--help`` for the rest. A bug still shows its traceback.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from agents.errors import OutputError, UserError
from sph4_env.cli import EXIT_USAGE, ArgumentParser

__all__ = ["EXIT_USAGE", "ArgumentParser", "main_guard"]


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr if file is None else file)


@contextmanager
def main_guard(prog: str, *, interrupt_status: int | None = 130) -> Iterator[None]:
    """Run a script's body: a :class:`UserError` (or an :class:`~sph4_env.files.OutputError`) becomes
    ``"<prog>: error: <message>"`` on stderr and exit 2; Ctrl-C exits with ``interrupt_status`` (130, as a shell
    reports SIGINT) without a traceback; warnings are printed as one line each."""
    previous: Callable = warnings.showwarning
    warnings.showwarning = _one_line_warning
    try:
        yield
    except (UserError, OutputError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE) from None
    except KeyboardInterrupt:
        if interrupt_status is None:
            raise
        raise SystemExit(interrupt_status) from None
    finally:
        warnings.showwarning = previous
