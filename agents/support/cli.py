"""What the command lines (``agents.commands``) share: an argument parser whose errors are one line, and the guard
that turns a user's mistake (:class:`~agents.support.errors.UserError`) into that line and exit status 2.

argparse prints its usage block before an error; here a mistake is one line naming the value and what is
allowed (``sph4-train: error: config key ppo.gamma = 1.5 is outside the allowed range [0, 1]``), with
``--help`` for the rest. A bug still shows its traceback.

What the guard makes one line besides a mistake: a file system that refuses a write (a full disk, a read-only
folder: the file named), a package of an extra that is not installed (the extra named, ``pip install
'sph4-env[train]'``), and Ctrl-C (what was kept and how to go on, exit status 130).
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from agents.support.errors import Interrupted, OutputError, UserError
from sph4_env.cli import EXIT_USAGE, ArgumentParser
from sph4_env.files import DISK_ERRNOS

__all__ = ["EXIT_INTERRUPTED", "EXIT_USAGE", "EXTRA_OF", "ArgumentParser", "main_guard", "missing_extra"]

#: Exit status after Ctrl-C (what a shell reports for SIGINT).
EXIT_INTERRUPTED = 130

#: The optional packages the commands import, by top-level module, and the extra of pyproject.toml that installs each.
EXTRA_OF = {
    "yaml": "train", "torch": "train", "stable_baselines3": "train", "tensorboard": "train", "tqdm": "train",
    "rich": "train", "matplotlib": "plot", "imageio": "plot", "PIL": "plot", "sb3_contrib": "tqc",
    "moviepy": "video", "roboticstoolbox": "bench", "scipy": "sweep", "ray": "sweep", "optuna": "sweep",
    "rl_zoo3": "zoo", "minari": "minari", "jax": "minari", "h5py": "minari", "sympy": "analysis",
    "mpmath": "analysis", "sphinx": "docs", "furo": "docs", "myst_parser": "docs",
}


def missing_extra(err: ImportError) -> str | None:
    """The one line for an optional package that is not installed (``err.name`` one of :data:`EXTRA_OF`'s), naming
    the extra that brings it; ``None`` for any other import error (a bug, kept with its traceback)."""
    name = (err.name or "").split(".")[0]
    extra = EXTRA_OF.get(name)
    if extra is None:
        return None
    return (f"this needs the package {name!r}, which is not installed: pip install 'sph4-env[{extra}]' "
            f"(or pip install -e '.[{extra}]' in a checkout)")


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr if file is None else file)


@contextmanager
def main_guard(prog: str, *, interrupt_status: int | None = EXIT_INTERRUPTED,
               interrupted: str | Callable[[], str] | None = None) -> Iterator[None]:
    """Run a script's body: a :class:`UserError` (or an :class:`~sph4_env.files.OutputError`) becomes
    ``"<prog>: error: <message>"`` on stderr and exit 2, as does a write the file system refuses (``OSError`` of
    :data:`~sph4_env.files.DISK_ERRNOS`, the file named) and a missing optional package (:func:`missing_extra`);
    Ctrl-C exits with ``interrupt_status`` (130, as a shell reports SIGINT) without a traceback, after
    ``"<prog>: interrupted: <what was kept and how to go on>"``: an :class:`~agents.support.errors.Interrupted`'s
    message (the library raises it where it knows), else ``interrupted`` (a string, or a callable asked then);
    warnings are printed as one line each."""
    previous: Callable = warnings.showwarning
    warnings.showwarning = _one_line_warning
    try:
        yield
    except (UserError, OutputError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE) from None
    except ImportError as err:
        message = missing_extra(err)
        if message is None:
            raise
        print(f"{prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE) from None
    except OSError as err:
        if err.errno not in DISK_ERRNOS:
            raise
        where = f" {err.filename}" if err.filename else ""
        print(f"{prog}: error: cannot write{where}: {err.strerror or err} (errno {err.errno}); the files written "
              "before are kept: free some space or choose another folder, then run it again", file=sys.stderr)
        raise SystemExit(EXIT_USAGE) from None
    except KeyboardInterrupt as err:
        if interrupt_status is None:
            raise
        said = str(err) if isinstance(err, Interrupted) else interrupted() if callable(interrupted) else interrupted
        if said:
            print(f"\n{prog}: interrupted: {said}", file=sys.stderr)
        raise SystemExit(interrupt_status) from None
    finally:
        warnings.showwarning = previous
