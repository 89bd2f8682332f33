"""File output that loses nothing: atomic writes, and output paths checked before any work is done.

Every file the package and its scripts write that a user keeps (run folders, checkpoints, reports, plots,
the shipped catalogue) goes through :func:`atomic_path`: the content is written to a temporary name in the
same folder, flushed to disk, and renamed over the target with ``os.replace`` (atomic on POSIX and
Windows); on an error the temporary file is removed and the target is left as it was.

Before a command computes anything it checks where it will write (:func:`output_folder`,
:func:`output_file`): a file where a folder must go (or a folder where a file must go), a path under a file,
a folder that cannot be written, or output that would replace what is there is an :class:`OutputError`
naming the path (and ``--force``); nothing is replaced silently. :func:`fresh_folder` picks the next free name
(``name-2``, ``name-3``, ...) for a default folder that is taken. A write that fails on the way (a full disk, a
read-only file system, a quota) is a :class:`WriteError` naming the file it was writing, with the file as it was.
"""

from __future__ import annotations

import errno
import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["DISK_ERRNOS", "OutputError", "WriteError", "atomic_path", "atomic_write_bytes", "atomic_write_text",
           "fresh_folder", "held", "output_file", "output_folder", "remove_held"]


class OutputError(ValueError):
    """An output path that cannot be written, or whose contents the command would replace (the message names the
    path, and ``--force`` where that is the way out). The scripts print it as one line and exit with 2."""


#: The ``OSError`` numbers that mean "the file system refused the write", not "the code is wrong": the disk or a
#: quota is full, the file system is read-only, permission is denied, the file is too large.
DISK_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EFBIG})


class WriteError(OutputError):
    """Writing ``path`` failed in the file system (:data:`DISK_ERRNOS`); what was at ``path`` before is unchanged.

    Attributes:
        path: The file that was being written (not the temporary name it was written under).
        errno: The ``OSError``'s number (``errno.ENOSPC`` for a full disk).
    """

    def __init__(self, path: str | os.PathLike, err: OSError):
        self.path, self.errno = Path(path), err.errno
        super().__init__(f"cannot write {self.path}: {err.strerror or err} (errno {err.errno}); what was there before "
                         "is unchanged: free some space or choose another folder, then run it again")


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; write it inside the ``with``; it becomes ``path`` on exit.

    The temporary name keeps ``path``'s suffix (``.model.zip.tmpXXXX.zip``), so writers that pick a format or
    append an extension from the name (SB3's ``save``, matplotlib's ``savefig``) see the right one. The
    parent folder is created if needed.
    """
    path = Path(path)
    tmp_path = path.with_name(f".{path.name}.tmp{os.getpid()}-{secrets.token_hex(4)}{path.suffix}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # Created here (O_EXCL: never someone else's file) with the mode a plain open() gives (umask applied),
        # unlike tempfile.mkstemp's private 0600: a report or a plot is meant to be read.
        os.close(os.open(tmp_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    except OSError as err:
        if err.errno in DISK_ERRNOS:
            raise WriteError(path, err) from None
        raise
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as f:  # the writer may have closed its own handle: flush through a new one
            os.fsync(f.fileno())
        os.replace(tmp_path, path)
    except BaseException as err:
        tmp_path.unlink(missing_ok=True)
        if isinstance(err, OSError) and err.errno in DISK_ERRNOS:
            raise WriteError(path, err) from None
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`); returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns ``path``."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def _writable_parent(path: Path, flag: str) -> None:
    """The nearest existing ancestor of ``path`` must be a writable folder (so ``path`` can be made under it)."""
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(f"{flag} {path}: {ancestor} is a file, so nothing can be written under it")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(f"{flag} {path}: the folder {ancestor} is not writable")


def held(folder: str | os.PathLike, patterns: tuple[str, ...]) -> list[Path]:
    """The entries of ``folder`` that match any of the glob ``patterns`` (sorted; none if it does not exist)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted({p for pattern in patterns for p in folder.glob(pattern)})


def output_folder(path: str | os.PathLike, *, holds: tuple[str, ...] = (), force: bool = False, flag: str = "--out",
                  what: str = "output") -> Path:
    """Check that ``path`` can be the output folder before anything is computed; returns it as a ``Path``.

    Raises :class:`OutputError` if it is a file, lies under a file or a folder that cannot be written, or
    already holds entries matching ``holds`` (glob patterns: what the command would replace) and not ``force``.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{flag} {path} is a file, not a folder")
    if path.is_dir():
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputError(f"{flag} {path}: the folder is not writable")
    else:
        _writable_parent(path, flag)
    there = held(path, holds)
    if there and not force:
        names = ", ".join(p.name for p in there[:4]) + (f" and {len(there) - 4} more" if len(there) > 4 else "")
        raise OutputError(f"{flag} {path} already holds {what} ({names}); pass --force to replace it, or choose "
                          f"another {flag}")
    return path


def output_file(path: str | os.PathLike, *, force: bool = False, flag: str = "--out") -> Path:
    """Check that ``path`` can be written as a file before anything is computed; returns it as a ``Path``.

    Raises :class:`OutputError` if it is a folder, lies under a file or an unwritable folder, or exists and not
    ``force``.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{flag} {path} is a folder, not a file")
    _writable_parent(path, flag)
    if path.exists() and not force:
        raise OutputError(f"{flag} {path} already exists; pass --force to replace it, or choose another {flag}")
    return path


def remove_held(folder: str | os.PathLike, patterns: tuple[str, ...]) -> list[Path]:
    """Remove the entries of ``folder`` matching ``patterns`` (files and folders; what ``--force`` replaces, so
    nothing of the old output stays mixed with the new); returns what was removed."""
    import shutil

    gone = held(folder, patterns)
    for p in gone:
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()
    return gone


def fresh_folder(default: str | os.PathLike, taken) -> Path:
    """``default`` if ``taken(default)`` is false, else the first of ``default-2``, ``default-3``, ... that is not."""
    default = Path(default)
    if not taken(default):
        return default
    k = 2
    while taken(default.with_name(f"{default.name}-{k}")):
        k += 1
    return default.with_name(f"{default.name}-{k}")
