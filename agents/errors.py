"""The exceptions that mean "the user asked for something that cannot be done", not "the code is wrong".

Library functions raise them with a message that names the value and what is allowed; the scripts print
that message as one line on stderr and exit with status 2 (:func:`agents.cli.main_guard`), the way
argparse treats a bad flag. :class:`~sph4_env.files.OutputError` (an output path in the way) is one of them,
raised by the env package, which does not import this one. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

from sph4_env.files import OutputError

__all__ = ["ConfigError", "OutputError", "ReportExistsError", "RunDataError", "RunFolderError", "TaskFileError",
           "UserError"]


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
