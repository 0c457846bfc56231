"""Ctrl-C in a training run: the first one stops it cleanly, a second one at once.

``StopOnCtrlC`` catches SIGINT around a training loop: the first Ctrl-C sets
``requested``, and the loop ends after its current batch with a checkpoint, so that
``--resume`` loses nothing; a second Ctrl-C raises KeyboardInterrupt where the run is
(its episodes since the last checkpoint are redone on resume). ``sigint_ignored``
builds collector workers that ignore SIGINT (a terminal's Ctrl-C reaches the whole
process group): they stop when the loop shuts them down, not halfway through a batch.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator

import mjnav.supervisor as supervisor


def _can_handle() -> bool:
    return threading.current_thread() is threading.main_thread() and callable(signal.getsignal(signal.SIGINT))


class StopOnCtrlC:
    """``with StopOnCtrlC() as stop: ... if stop.requested: break``. Off the main thread,
    or where SIGINT is not handled by Python (ignored), it does nothing."""

    def __init__(self):
        self.requested = False
        self._previous = None

    def __enter__(self) -> "StopOnCtrlC":
        if _can_handle():
            self._previous = signal.signal(signal.SIGINT, self._on_sigint)
        return self

    def __exit__(self, *exc) -> bool:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None
        return False

    def _on_sigint(self, signum, frame) -> None:
        if supervisor.repeated_sigint():  # the terminal's copy of the same Ctrl-C
            return
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while the lines inside run: processes they start inherit it."""
    if not _can_handle():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
