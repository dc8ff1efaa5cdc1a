"""Signals as the tool handles them: a clean stop that finalises logs, marks run folders and keeps results.

Light on purpose (stdlib only): every command installs these handlers before it imports anything heavy.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager


class Interrupted(Exception):  # noqa: N818 - it is a signal, not an error
    """SIGINT/SIGTERM arrived during a run; the run stops cleanly and the log is finalized."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)  # the only argument, so the exception pickles across processes
        self.signum = int(signum)

    def __str__(self) -> str:
        return signal.Signals(self.signum).name


def raise_interrupted(signum: int, frame: object) -> None:
    """Signal handler for processes that only wait (sweep parents): stop now, through the clean-up path."""
    raise Interrupted(signum)


_STOP_REQUESTED: list[int] = []


def request_stop(signum: int, frame: object) -> None:
    """Signal handler for processes that simulate: note the signal, stop at the next control tick.

    Raising inside the handler could land in the middle of writing a log record and leave a chunk half
    written; the loop checks this flag at a safe point instead (every control tick, about 1 ms of wall time).
    """
    _STOP_REQUESTED.append(int(signum))


@contextmanager
def simulating_signals():
    """While this process simulates, a signal that would raise at once is noted for the next tick instead."""
    swapped = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(sig) is raise_interrupted:
                swapped[sig] = signal.signal(sig, request_stop)
    try:
        yield
    finally:
        for sig, handler in swapped.items():
            signal.signal(sig, handler)


def check_stop() -> None:
    """Raise Interrupted at a safe point if a signal was noted (the simulation loop calls this)."""
    if _STOP_REQUESTED:
        # The noted signal is consumed here: it stops this run, not every later run of the process.
        signum = _STOP_REQUESTED[0]
        _STOP_REQUESTED.clear()
        raise Interrupted(signum)
