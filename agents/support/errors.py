"""The exceptions that mean "the user asked for something that cannot be done", not "the code is wrong".

Library functions raise them with a message that names the value and what is allowed; the scripts print
that message as one line on stderr and exit with status 2 (:func:`agents.support.cli.main_guard`), the way
argparse treats a bad flag. :class:`~sph4_env.files.OutputError` (an output path in the way) is one of them,
raised by the env package, which does not import this one. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import signal
import threading
from typing import Self

from sph4_env.files import OutputError

__all__ = [
    "ConfigError",
    "InterruptWatch",
    "Interrupted",
    "OutputError",
    "ReportExistsError",
    "RunDataError",
    "RunFolderError",
    "TaskFileError",
    "UserError",
]


class UserError(Exception):
    """A user's mistake (a value, a file, a folder); the message says which and what is allowed."""


class ConfigError(UserError, ValueError):
    """A config key that does not exist, or a value of the wrong type or outside its range."""


class TaskFileError(UserError, ValueError):
    """A task file that is not JSON or does not have the shape of a task list."""


class RunFolderError(UserError, FileNotFoundError):
    """A run or model folder that does not exist, or has no usable model or checkpoint."""


class RunDataError(UserError, ValueError):
    """A run folder whose files lack what was asked of them (e.g. a log without validation rows)."""


class ReportExistsError(UserError, OutputError, FileExistsError):
    """An evaluation report would replace one that is already there (``--force`` allows it)."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C, with what was kept and how to go on (the message); the scripts print it as one line and exit with 130
    (:func:`agents.support.cli.main_guard`)."""


class InterruptWatch:
    """Ctrl-C taken at the next safe point of a loop.

    A ``KeyboardInterrupt`` raised while the interpreter runs a garbage-collector callback is printed as "Exception
    ignored in ..." with a traceback and dropped (jax, which Minari's collector imports, registers one:
    ``_xla_gc_callback``), so a loop could run on through the user's Ctrl-C. Inside ``with InterruptWatch() as
    watch:`` SIGINT only records itself; ``watch.check()``, called once per step of the loop, raises
    ``KeyboardInterrupt`` there. Keep the steps short (an episode, not an epoch). Outside the main thread, where
    signal handlers cannot be set, Python's own handling stays.
    """

    def __init__(self) -> None:
        self.seen = False
        self._previous = None

    def _handler(self, signum, frame) -> None:
        self.seen = True

    def __enter__(self) -> Self:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)

    def check(self) -> None:
        """Raise ``KeyboardInterrupt`` if a Ctrl-C came in since ``__enter__``."""
        if self.seen:
            raise KeyboardInterrupt
