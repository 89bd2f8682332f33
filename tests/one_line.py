"""The check the command-line tests share: a command's ``main(argv)`` refuses with one line and exit status 2."""

from __future__ import annotations

import re

import pytest

#: A line of the progress display (``evaluation  32/32 episodes  100%  17 episodes/s ...``): not a failure.
PROGRESS_LINE = re.compile(r" \d+%  .*/s ")


def one_line(capsys, main, argv, message: str, status: int = 2, *, skip_notes: bool = False) -> str:
    """``main(argv)`` exits with ``status`` and exactly one line on stderr, containing ``message``, no traceback;
    returns that line. ``skip_notes``: warnings and progress lines printed before it are not counted."""
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == status
    err = capsys.readouterr().err
    lines = [line for line in err.strip().splitlines()
             if line and not (skip_notes and (line.startswith("warning: ") or PROGRESS_LINE.search(line)))]
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in err, err
    return lines[0]
