"""Signals as the tool handles them: a clean stop that finalises logs, marks run folders and keeps results.

SIGINT, SIGTERM, SIGHUP (the terminal closed) and SIGQUIT all stop the same way, with exit code 128 + the
signal's number. Light on purpose (stdlib only): ``igps_cli.__main__`` installs these handlers before it
imports anything else, so every command has them from its first line to its exit.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

#: the signals that stop a command cleanly (log finalised, summary.json written, exit 128 + number)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)


class Interrupted(BaseException):  # noqa: N818 - it is a signal, not an error
    """A stop signal arrived during a run; the run stops cleanly and the log is finalized.

    A ``BaseException``, as ``KeyboardInterrupt`` is: the handlers raise it wherever the process is, and an
    ``except Exception`` there (a damaged log's "not an igps log", a plug-in's "broken plug-in", a
    library's own retry) must not take a stop for an error and carry on.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signum)  # the only argument, so the exception pickles across processes
        self.signum = int(signum)

    def __str__(self) -> str:
        return signal.Signals(self.signum).name


_STOP_REQUESTED: list[int] = []

#: the signal this process is stopping for, once an ``Interrupted`` has been raised (empty until then)
_STOPPING: list[int] = []


def raise_interrupted(signum: int, frame: object) -> None:
    """Signal handler for processes that only wait (sweep parents): stop now, through the clean-up path.

    The signal is noted as well: an exception raised in a handler that lands in a ``__del__`` or a weakref
    callback is printed and swallowed by Python, and the next ``check_stop`` must still see the stop.

    Once the process is stopping, a further signal (Ctrl-C pressed twice, ``timeout`` and the shell both
    signalling the group) is only noted: raised, it would cut the first stop's clean-up short (the workers
    stopped and waited for, the logs finalised, the one message printed) and end in a traceback.
    """
    code = getattr(frame, "f_code", None)
    if code is not None and code.co_filename.startswith("<frozen importlib") and code.co_name == "cb":
        # importlib's module-lock weakref callback: an exception raised there is printed ("Exception
        # ignored in ... cb", a traceback) and lost. The same signal again in a moment lands elsewhere.
        import threading

        threading.Timer(0.01, os.kill, (os.getpid(), int(signum))).start()
        return
    _STOP_REQUESTED.append(int(signum))
    if _STOPPING:
        return
    _STOPPING.append(int(signum))
    raise Interrupted(signum)


#: the thread running a plug-in's code now (its ``threading.get_ident()``), 0 in igps's own (``plugin_zone``)
_IN_PLUGIN = [0]


def request_stop(signum: int, frame: object) -> None:
    """Signal handler for processes that simulate: note the signal, stop at the next control tick.

    Raising inside the handler could land in the middle of writing a log record and leave a chunk half
    written; the loop checks this flag at a safe point instead (every control tick, about 1 ms of wall time).
    In a plug-in's code there is no such record to protect, and the plug-in may never return to the loop (a
    ``time.sleep``, a busy loop): there the stop is raised at once, if it is this thread's (a handler runs on
    the main thread; a Dask worker simulates on another, where the stop waits for the tick). Called as a
    plain function from another thread (a watchdog), it only notes the stop.
    """
    _STOP_REQUESTED.append(int(signum))
    if _IN_PLUGIN[0] and _IN_PLUGIN[0] == threading.get_ident():
        raise Interrupted(signum)


#: a stop still not acted on this long after it was noted: the process is stuck where no tick comes (a
#: control tick takes about a millisecond); a signal within it is the same stop, such as a process group's
#: SIGTERM and the terminal's SIGHUP together
STUCK_S = 0.5
#: when the oldest stop not yet acted on was noted (``time.monotonic``)
_NOTED_AT = [0.0]


def request_stop_or_force(signum: int, frame: object) -> None:
    """``request_stop`` for the CLI's own simulating process, where a person may press Ctrl-C again.

    A signal that comes while an earlier stop has waited ``STUCK_S`` to be acted on raises at once,
    wherever the process is (igps's code is blocked where no tick comes, or a plug-in swallowed the stop);
    the next such signal ends the process at once, without its clean-up (the run folder's summary.json
    then still says ``running``; the log reads up to its last complete chunk). Pool workers keep
    ``request_stop``: the process group's signal and the one their parent forwards are one stop.
    """
    now = time.monotonic()
    waited = now - _NOTED_AT[0] if _STOP_REQUESTED else 0.0
    if len(_STOP_REQUESTED) >= 2 and waited >= STUCK_S:  # forced once already, to no effect
        name = signal.Signals(signum).name
        os.write(2, f"error: interrupted ({name}) again; exiting without clean-up\n".encode())
        os._exit(128 + int(signum))
    if not _STOP_REQUESTED:
        _NOTED_AT[0] = now
    request_stop(signum, frame)
    if waited >= STUCK_S:
        raise Interrupted(signum)


def plugin_zone() -> list[int]:
    """The flag ``request_stop`` reads: the ident of the thread that runs a plug-in's code now, else 0.

    Its callers set it in a ``try`` and put the outer value back in its ``finally`` (a signal may raise
    anywhere, a context manager's ``__enter__`` included, and the flag must never stay set); they call
    ``check_stop`` on entering a plug-in's code, so that a stop noted just before is not left waiting for a
    tick that a blocked plug-in never reaches.
    """
    return _IN_PLUGIN


def stop_acted_on() -> None:
    """Forget the stops noted so far: the ``Interrupted`` that stops for them is on its way up.

    For a stop raised inside a plug-in's code (``request_stop``): noted as well, in case the raise lands
    where Python swallows exceptions, it would otherwise count as a second signal during the clean-up.
    """
    _STOP_REQUESTED.clear()


@contextmanager
def simulating_signals():
    """While this process simulates, a signal that would raise at once is noted for the next tick instead.

    Only the CLI's own process has ``raise_interrupted`` installed, so it gets ``request_stop_or_force``.
    """
    swapped = {}
    if threading.current_thread() is threading.main_thread():
        for sig in STOP_SIGNALS:
            if signal.getsignal(sig) is raise_interrupted:
                swapped[sig] = signal.signal(sig, request_stop_or_force)
    try:
        yield
    finally:
        for sig, handler in swapped.items():
            signal.signal(sig, handler)


def stopping(signum: int) -> None:
    """This process is stopping for ``signum`` (a command's guard saw its work end in ``Interrupted``).

    From here on ``raise_interrupted`` only notes a signal: what remains is clean-up and the one message.
    """
    if not _STOPPING:
        _STOPPING.append(int(signum))


@contextmanager
def deferred_stop() -> Iterator[None]:
    """Within it, a stop signal is noted instead of raised; it is raised (``Interrupted``) as the block ends.

    For a step that must not be cut in two: a pool starting a worker. The parent hands the fork server the
    worker's queues and then reads the new pid; interrupted in between, it knows of no worker to stop or to
    wait for, frees the queues (their named semaphores are unlinked) while the new worker is still opening
    them, and the worker dies with a ``SemLock._rebuild … FileNotFoundError`` traceback on the terminal.
    """
    with simulating_signals():
        try:
            yield
        except Exception:
            # The same signal may have ended the fork server (a group's SIGTERM): its EOF or refused
            # connection is the stop's doing, and said as the stop.
            signum = stop_signal()
            if signum is None:
                raise
            _STOP_REQUESTED.clear()
            stopping(signum)
            raise Interrupted(signum) from None
    if _STOP_REQUESTED:
        stopping(_STOP_REQUESTED[0])  # the clean-up that follows waits for the workers: not to be cut short
    check_stop()


@contextmanager
def blocked(signums: set[int]) -> Iterator[None]:
    """Within it, ``signums`` are blocked in this thread, and so in the threads and processes it starts.

    A blocked signal waits, and is delivered when the block ends. A thread inherits its creator's mask
    and a process its spawner's, through exec: what a library starts inside (a Dask cluster's event-loop
    thread, and the worker processes it spawns) keeps them blocked for good.
    """
    old = signal.pthread_sigmask(signal.SIG_BLOCK, signums)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def stop_signal() -> int | None:
    """The stop signal this process received and is stopping for, or has noted and not acted on; else None.

    What an error that follows a signal is, when the signal's own ``Interrupted`` did not arrive: CPython
    turns an exception raised by a handler inside an import's error path into a ``TypeError`` ("expected a
    message argument"), and a fork server the same signal ended makes its client fail with an EOF.
    """
    # Read in a call of its own: entering a function runs the Python handler of a signal that C has caught
    # but the interpreter has not yet handled (the fork server's EOF can come first).
    return _noted()


def _noted() -> int | None:
    return (_STOPPING or _STOP_REQUESTED or [None])[0]


def stop_requested() -> bool:
    """A stop signal was noted and not yet acted on (for loops in C++ that poll a Python callback)."""
    return bool(_STOP_REQUESTED)


def check_stop() -> None:
    """Raise Interrupted at a safe point if a signal was noted (the simulation loop calls this)."""
    if _STOP_REQUESTED:
        # The noted signal is consumed here: it stops this run, not every later run of the process.
        signum = _STOP_REQUESTED[0]
        _STOP_REQUESTED.clear()
        raise Interrupted(signum)


def set_parent_death_signal(signum: int) -> bool:
    """Ask the kernel to send ``signum`` to this process when its parent dies (Linux ``PR_SET_PDEATHSIG``).

    Returns False where there is no such call (not Linux); the caller keeps its other guard then.
    """
    import ctypes
    import ctypes.util

    pr_set_pdeathsig = 1  # <linux/prctl.h>
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(pr_set_pdeathsig, int(signum), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def wait_for_exit(pid: int, poll_s: float = 0.5) -> None:
    """Block until process ``pid`` has ended (a pidfd where the kernel has one, else polling)."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return
    except (AttributeError, OSError):
        fd = None
    if fd is not None:
        try:
            select.select([fd], [], [])
        finally:
            os.close(fd)
        return
    while True:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        except PermissionError:
            pass
        time.sleep(poll_s)


def install(handler) -> dict[int, object]:
    """Set ``handler`` for every stop signal; the old handlers, for ``restore``."""
    old = {}
    for sig in STOP_SIGNALS:
        with contextlib.suppress(ValueError, OSError):  # not the main thread, or not on this platform
            old[sig] = signal.signal(sig, handler)
    return old


def ignore_stop_signals() -> None:
    """From here on, every stop signal is ignored: for a process whose command has ended and said how."""
    for sig in STOP_SIGNALS:
        with contextlib.suppress(ValueError, OSError):  # not the main thread, or not on this platform
            signal.signal(sig, signal.SIG_IGN)


def restore(old: dict[int, object]) -> None:
    """Put back the handlers ``install`` replaced."""
    for sig, handler in old.items():
        signal.signal(sig, handler)
