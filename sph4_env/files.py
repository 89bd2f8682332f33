"""Atomic file output: a reader never sees a half-written file, an interrupt never leaves one behind.

Every file the package and its scripts write that a user keeps (run folders, checkpoints, reports, plots,
the shipped catalogue) goes through :func:`atomic_path`: the content is written to a temporary name in the
same folder, flushed to disk, and renamed over the target with ``os.replace`` (atomic on POSIX and
Windows); on an error the temporary file is removed and the target is left as it was.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text"]


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; write it inside the ``with``; it becomes ``path`` on exit.

    The temporary name keeps ``path``'s suffix (``.model.zip.tmpXXXX.zip``), so writers that pick a format or
    append an extension from the name (SB3's ``save``, matplotlib's ``savefig``) see the right one. The
    parent folder is created if needed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = path.with_name(f".{path.name}.tmp{os.getpid()}-{secrets.token_hex(4)}{path.suffix}")
    # Created here (O_EXCL: never someone else's file) with the mode a plain open() gives (umask applied),
    # unlike tempfile.mkstemp's private 0600: a report or a plot is meant to be read.
    os.close(os.open(tmp_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as f:  # the writer may have closed its own handle: flush through a new one
            os.fsync(f.fileno())
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`); returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns ``path``."""
    return atomic_write_bytes(path, text.encode("utf-8"))
