"""Progress of the long phases (imitation, DAgger rounds, PPO, the final evaluation): count, rate and ETA.

In a terminal, a tqdm bar that redraws in place; otherwise (a log file, CI) a plain line every
``interval`` seconds and one at the end, so a log reads as a history instead of one line of carriage
returns::

    imitation: demonstrations  61,312/60,000 steps  100%  38.2k steps/s  0:00:01 elapsed  ETA 0:00:00

Why not tqdm alone: tqdm writes ``\\r`` updates whatever the stream, which a log file keeps as one long line.
"""

from __future__ import annotations

import math
import sys
import time
from typing import IO, Self

__all__ = ["Progress"]


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = round(seconds)
    return f"{seconds // 3600}:{seconds % 3600 // 60:02d}:{seconds % 60:02d}"


def _rate(value: float) -> str:
    return f"{value / 1e3:.1f}k" if value >= 1e4 else f"{value:.0f}"


class Progress:
    """A counter towards ``total`` with rate and ETA; a context manager that closes itself.

    Args:
        desc: What is counted (``"imitation: demonstrations"``).
        total: The expected count (an estimate is fine: the display goes past 100 % without harm).
        unit: The unit of the count (``"steps"``, ``"episodes"``).
        enabled: ``False`` shows nothing.
        stream: Where to write (default ``sys.stdout``).
        interval: Seconds between lines when ``stream`` is not a terminal.
    """

    def __init__(self, desc: str, total: float, unit: str = "steps", *, enabled: bool = True,
                 stream: IO[str] | None = None, interval: float = 10.0):
        self.desc, self.total, self.unit, self.enabled = desc, float(total), unit, enabled
        self.stream = stream if stream is not None else sys.stdout
        self.interval = interval
        self.count = 0.0
        self._start = self._last = time.perf_counter()
        self._bar = None
        if enabled and getattr(self.stream, "isatty", lambda: False)():
            try:
                from tqdm import tqdm
            except ImportError:  # the train extra brings tqdm; without it, lines
                tqdm = None
            if tqdm is not None:
                self._bar = tqdm(total=total, desc=desc, unit=f" {unit}", unit_scale=True, file=self.stream,
                                 dynamic_ncols=True, leave=True)

    def update(self, n: float = 1) -> None:
        """Count ``n`` more."""
        self.count += n
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(n)
            return
        now = time.perf_counter()
        if now - self._last >= self.interval:
            self._last = now
            self._line()

    def close(self) -> None:
        """The final state (a last line, or the finished bar)."""
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        else:
            self._line()
        self.enabled = False

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self._start

    @property
    def rate(self) -> float:
        """Count per second so far."""
        return self.count / self.elapsed if self.elapsed > 0 else 0.0

    def _line(self) -> None:
        rate = self.rate
        left = max(self.total - self.count, 0.0) / rate if rate > 0 else math.inf
        share = f"{100.0 * self.count / self.total:3.0f}%" if self.total > 0 else ""
        print(f"{self.desc}  {self.count:,.0f}/{self.total:,.0f} {self.unit}  {share}  {_rate(rate)} {self.unit}/s  "
              f"{_clock(self.elapsed)} elapsed  ETA {_clock(left)}", file=self.stream, flush=True)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
