"""What the Ctrl-C tests share: their child process starts with SIGINT at its default disposition."""

from __future__ import annotations

import signal


def default_sigint() -> None:
    """``preexec_fn`` of a child about to be interrupted: SIGINT at its default, as a shell gives a command. An xdist
    worker whose SIGINT an earlier test left ignored would pass the ignore on (SIG_IGN is inherited across exec, and
    Python then installs no KeyboardInterrupt handler), and the job would run to its end through the signal."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
