"""The process pools' fork server: started as early as a command can, so its imports overlap the command's.

Light on purpose (os, signal, multiprocessing): ``igps_cli.cli.main`` imports it before typer has parsed
anything, when the command line already says a pool will run. The pools themselves live in
``igps_cli.experiments.executors``.
"""

from __future__ import annotations

import os
import signal
from multiprocessing import get_context

#: what the fork server imports once, before it forks any worker (the runner and toppra)
PRELOAD = "igps_cli.experiments.preload"


def default_jobs() -> int:
    """All cores of the machine."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def runs_pool(executor: str, jobs: int | None) -> bool:
    """Whether a command with this ``--executor`` and ``--jobs`` (None: all cores) runs a local process pool.

    With one job the local executor runs in the command's own process; Dask brings its own workers.
    """
    return executor == "local" and (jobs or default_jobs()) > 1


def pool_context():
    """Workers fork from a clean server process that has imported the simulation once.

    Not plain fork: the parent may hold pybullet, OMPL or BLAS threads that a fork would copy half-way.
    forkserver starts one fresh process, preloads the runner and toppra (``igps_cli.experiments.preload``:
    most of a second of imports, scipy above all) and forks every worker from it, so a pool starts in
    milliseconds, not seconds.
    """
    ctx = get_context("forkserver")
    ctx.set_forkserver_preload([PRELOAD])
    return ctx


def start_worker_server() -> None:
    """Start the pools' fork server now, so that its imports run while the caller is still setting up.

    A command that will run a pool calls this first thing: the server's second of imports then overlaps
    the command's own (typer, the scenario models, validation) instead of delaying the first run. Harmless
    if no pool follows: the server exits with this process. Idempotent.
    """
    from multiprocessing import forkserver

    pool_context()
    start_resource_tracker()  # first: its own start unblocks SIGINT when done (it blocks it for its child)
    # SIGINT blocked while the server is made: the mask survives its exec, so a Ctrl-C to the process group
    # during its start-up waits until ``preload`` ignores it (here it is delivered at the unblock).
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        forkserver.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker so that no stop signal to the process group ends it.

    The tracker ignores SIGINT and SIGTERM itself, but not SIGHUP or SIGQUIT: killed by one sent to the
    group, it was started again by the next semaphore made or freed, and the new one, asked to forget
    semaphores it never knew, printed a ``KeyError`` traceback for each after the command's own line.
    Blocked while it is spawned, they stay blocked in it (the mask survives the exec; the tracker
    unblocks only the two it ignores), and here they are delivered as soon as it is made. Idempotent.
    """
    from multiprocessing import resource_tracker

    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGHUP, signal.SIGQUIT})
    try:
        resource_tracker.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
