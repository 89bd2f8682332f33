"""agents/support/progress.py: the lines a long phase writes where no terminal shows a bar (a log file, CI)."""

from __future__ import annotations

import io
import time

from agents.support.progress import Progress


def test_lines_with_count_rate_and_eta_when_not_a_terminal():
    stream = io.StringIO()  # not a tty: plain lines
    with Progress("imitation: demonstrations", 1000, "episodes", stream=stream, interval=0.0) as progress:
        for _ in range(4):
            time.sleep(0.002)
            progress.update(250)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 5  # one per update (interval 0) and the closing one
    assert lines[-1].startswith("imitation: demonstrations  1,000/1,000 episodes  100%")
    assert "episodes/s" in lines[-1] and "elapsed  ETA 0:00:00" in lines[-1]
    assert "\r" not in stream.getvalue()
    assert "250/1,000 episodes   25%" in lines[0] and "ETA" in lines[0]


def test_quiet_when_disabled_and_one_line_for_a_short_phase():
    stream = io.StringIO()
    with Progress("x", 10, stream=stream, enabled=False) as progress:
        progress.update(10)
    assert stream.getvalue() == ""
    with Progress("evaluation", 3, "episodes", stream=stream) as progress:  # default interval 10 s
        progress.update(3)
    assert stream.getvalue().count("\n") == 1 and progress.count == 3
