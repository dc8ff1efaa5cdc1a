"""Where runs execute: one job per run, on a local process pool (default) or on a Dask cluster.

Every run is a plain, picklable ``Job`` (the scenario as data plus where to write), executed by ``run_job``
in a worker; the same job gives the same numbers in any process, so results depend neither on the executor
nor on the number of workers.

``make_executor`` builds the ``execute(jobs, workers) -> Iterator[JobResult]`` callable that ``compare``,
``tune-kf`` and ``batch`` take. Both kinds it makes survive a worker that dies mid-run (the OOM killer, a
lost machine): the run is retried a bounded number of times, then reported as an error result, and every
other result is kept. Dask is imported only when a Dask executor is made, so the local path never pays for it.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import secrets
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing.process import BaseProcess
from multiprocessing.util import Finalize
from pathlib import Path
from typing import Literal

from igps_cli import config as C
from igps_cli.errors import IgpsError, bug_line, first_line
from igps_cli.experiments.pool_server import default_jobs, pool_context, start_resource_tracker
from igps_cli.io.run_folder import save_run_traceback, save_traceback
from igps_cli.signals import blocked, check_stop, deferred_stop
from igps_cli.summary import Summary


@dataclass(frozen=True)
class Job:
    """One run: a key for the results, the scenario as data, and the parent folder of its run folder.

    ``source`` names the run in its errors, validation's and the run's own (``run_scenario``'s): the
    scenario file it came from, with what the sweep changed (``configs/x.yaml (joint_traj, seed 3)``).

    ``task`` is what the worker does with the scenario: ``"run"`` (simulate it) or ``"filter_properties"``
    (its filter's own properties, no simulation: a sweep's other half-second of CPU a point, which must
    spread over the workers as the runs do, not wait in the parent).
    """

    key: str
    scenario: dict
    out_dir: str | None
    source: str = "job"
    task: Literal["run", "filter_properties"] = "run"
    #: where a bug's traceback is saved when the run has no folder of its own (a tune-kf point); its
    #: folder must exist. None: the traceback travels only in the error text.
    traceback_file: str | None = None


@dataclass(frozen=True)
class JobResult:
    """The summary of a finished run, or the error that stopped it.

    ``run_dir`` is the run's folder whenever one was made, a failed run's too (its log and summary.json
    keep what ran up to the error): a finished run is one with a ``summary``, not one with a folder.
    """

    key: str
    summary: Summary | None
    error: str | None
    run_dir: str | None
    wall_s: float
    #: True when the run did not finish for a reason outside the scenario (its worker died, the cluster went
    #: away): ``batch --resume`` runs it again, while a scenario's own error is a result and is kept.
    lost: bool = False
    #: what a ``filter_properties`` job computed (no summary: nothing was simulated)
    values: dict[str, float] | None = None


def run_job(job: Job) -> JobResult:
    """Run one job (in a worker process): validate, run, summarize. Domain errors become results."""
    from igps_cli.runner import run_scenario
    from igps_cli.signals import simulating_signals

    t0 = time.perf_counter()
    try:
        cfg = C.validate_dict(job.scenario, job.source)
        if job.task == "filter_properties":
            from igps_cli.estimation.properties import filter_properties

            values = filter_properties(cfg)
            return JobResult(job.key, None, None, None, time.perf_counter() - t0, values=values)
        with simulating_signals():
            r = run_scenario(
                cfg,
                out_dir=Path(job.out_dir) if job.out_dir else None,
                write=job.out_dir is not None,
                source=job.source,
            )
        return JobResult(
            job.key, r.summary, None, str(r.run_dir) if r.run_dir else None, time.perf_counter() - t0
        )
    except IgpsError as e:
        # A run that failed once its folder existed keeps what ran there: its folder goes with the error.
        kept = getattr(e, "igps_run_dir", None)
        return JobResult(job.key, None, str(e), kept, time.perf_counter() - t0)


def _worker_init(parent_pid: int) -> None:
    """Workers leave Ctrl-C to the parent, stop cleanly on SIGTERM/SIGHUP/SIGQUIT, and die with the parent.

    A pool worker blocks on a queue whose pipe it holds both ends of, so it never sees the parent go: a
    worker left behind by a killed (or already exited) parent would run on and hold the parent's stdout open,
    and ``igps compare … | cat`` would never end. Two guards: the kernel sends SIGTERM when the worker's own
    parent (the forkserver) dies, and a watchdog thread follows the igps process itself.
    """
    from igps_cli.signals import STOP_SIGNALS, request_stop, set_parent_death_signal

    _stdout_to_stderr()
    # After the worker's own clean-up (its result queue flushed, exit priority -5), before Python would wait
    # for the threads a plug-in left running, which kept the worker, and the sweep, from ever ending.
    Finalize(None, _exit_past_plugin_threads, exitpriority=-100)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for sig in STOP_SIGNALS:
        if sig != signal.SIGINT:
            signal.signal(sig, request_stop)
    set_parent_death_signal(signal.SIGTERM)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="igps-parent-watch", daemon=True).start()


def _exit_past_plugin_threads() -> None:
    """As a worker exits: not waiting for the threads a plug-in left running (``exit_past_stray_threads``)."""
    from igps_cli.strategies import plugins_loaded

    if plugins_loaded():
        from igps_cli.strategies.foreign import exit_past_stray_threads

        exit_past_stray_threads(0)


def _stdout_to_stderr() -> None:
    """A worker's file descriptor 1 is its stderr: the parent's stdout is the command's (its ``--json``).

    A worker never writes to stdout itself; what a plug-in prints, from a thread or from C as well, would
    otherwise land in the middle of the parent's JSON (the pool's workers share the parent's stdout).
    """
    with contextlib.suppress(OSError, ValueError):  # no fd 2, or stdout already closed: nothing to protect
        sys.stdout.flush()
        os.dup2(2, 1)


#: held while a worker runs a job, so the watchdog lets a stopped run finish its summary before exiting
_JOB_LOCK = threading.Lock()
_ORPHANED = threading.Event()
#: how long an orphaned worker waits for its run to stop at a control tick and write its summary
ORPHAN_GRACE_S = 20.0


def _watch_parent(parent_pid: int) -> None:
    """Wait for the igps process to end; then stop the run in progress (summary written) and exit."""
    from igps_cli.signals import request_stop, wait_for_exit

    wait_for_exit(parent_pid)
    _ORPHANED.set()
    request_stop(signal.SIGTERM, None)
    if _JOB_LOCK.acquire(timeout=ORPHAN_GRACE_S):
        _JOB_LOCK.release()
    os._exit(128 + signal.SIGTERM)


def _pool_job(job: Job) -> JobResult:
    """``run_job_guarded`` in a pool worker: no new job once the parent is gone (the queue may hold some)."""
    with _JOB_LOCK:
        if _ORPHANED.is_set():
            os._exit(128 + signal.SIGTERM)
        return run_job_guarded(job)


def _dask_job(job: Job) -> JobResult:
    """``run_job_guarded`` in a Dask worker, under the lock that ``_dask_worker_setup``'s handler waits on."""
    from igps_cli.signals import Interrupted

    with _JOB_LOCK:
        if _ORPHANED.is_set():  # the batch was stopped: the queued runs do not start
            raise Interrupted(signal.SIGTERM)
        return run_job_guarded(job)


def _dask_worker_setup(log: str | None = None) -> None:
    """In each Dask worker process: a stop signal ends the run at a control tick, then the process.

    Dask runs tasks in threads and, left alone, a SIGTERM (the nanny closing, ``timeout``, a pipeline's
    group) ends the worker at once, with the run's log unfinalised. Here the signal is noted for the run's
    loop, the run writes its summary, and only then does the worker exit. ``log``: the file the igps
    process sends distributed's log to; the worker's goes there too (a worker whose scheduler closes
    under it logs an ERROR traceback on the terminal otherwise).
    """
    from igps_cli.signals import STOP_SIGNALS, request_stop

    _stdout_to_stderr()
    if log is not None:
        # errors only: a worker outlives the igps process's own use of the file by a moment, and its
        # INFO lines as it closes made the file again after igps had removed it, named by nothing
        handler, _ = _log_dask_to(Path(log))
        handler.setLevel(logging.ERROR)

    def stop(signum: int, frame: object) -> None:
        _ORPHANED.set()  # no queued run starts after this one
        request_stop(signum, frame)
        threading.Thread(target=_exit_when_idle, args=(signum,), daemon=True).start()

    for sig in STOP_SIGNALS:
        try:
            signal.signal(sig, stop)
        except ValueError:  # not the worker's main thread: keep Dask's own handling
            return


def _stop_dask_runs(client, futures: list) -> None:
    """The consumer stopped (a signal): our own workers stop their runs at a control tick and summarize.

    Closing the cluster at once would end the worker processes with the runs' logs unfinalised. Best
    effort and bounded: whatever does not answer within the grace period is closed anyway.
    """
    from distributed import wait as dask_wait

    with contextlib.suppress(Exception):
        client.run(_stop_worker_runs)
        dask_wait(futures, timeout=ORPHAN_GRACE_S)


def _stop_worker_runs() -> None:
    """In a Dask worker: stop the run in progress at its next tick, and start no other (``_dask_job``)."""
    from igps_cli.signals import request_stop

    _ORPHANED.set()
    request_stop(signal.SIGTERM, None)


def _exit_when_idle(signum: int) -> None:
    if _JOB_LOCK.acquire(timeout=ORPHAN_GRACE_S):
        _JOB_LOCK.release()
    os._exit(128 + signum)


# ------------------------------------------------------------------------------------ executor factory
#: What ``compare``, ``tune-kf`` and ``batch`` call to run jobs: (jobs, workers) -> results as they finish.
Execute = Callable[[list[Job], int], Iterator[JobResult]]

EXECUTORS = ("local", "dask")


class ExecutorError(IgpsError):
    """The executor cannot be started or reached (a wrong ``--scheduler`` address, Dask not installed)."""


#: how a bug in a run starts its error text (``batch`` exits 3 on one)
INTERNAL_ERROR = "internal error:"


def is_bug(error: str | None) -> bool:
    """Whether a run's error text is a bug's (``run_job_guarded``'s), not one of the scenario's."""
    return (error or "").startswith(INTERNAL_ERROR)


def error_text(error: str | None) -> str:
    """A failed run's error as printed: a bug's first line (its traceback is saved), any other error whole.

    A worker's validation can list several problems, one a line, and each is the user's to read.
    """
    return first_line(error) if is_bug(error) else (error or "").strip()


def run_job_guarded(job: Job) -> JobResult:
    """``run_job`` for batches: a bug in one run becomes that run's error result, traceback included.

    Interactive commands let a bug raise (it is a bug, the traceback must be seen); a batch of a hundred runs
    must not lose ninety-nine results to one of them, so the traceback travels in the error text instead,
    after a first line that the commands print alone. That line is ``igps run``'s: whose bug it is (a
    plug-in strategy's, named here because only this process has the exception's frames) and where the
    traceback was saved: ``traceback.txt`` in the run folder when the run had one, else the job's
    ``traceback_file``.
    """
    from igps_cli.signals import Interrupted
    from igps_cli.strategies import culprit

    t0 = time.perf_counter()
    try:
        return run_job(job)
    except Interrupted:
        raise  # a stop, not a result: the parent is interrupting the batch
    except Exception as e:
        tb = traceback.format_exc(limit=20)
        saved = save_run_traceback(getattr(e, "igps_run_dir", None), tb)
        if saved is None and job.traceback_file is not None:
            saved = save_traceback(job.traceback_file, tb)
        where = f"traceback saved to {saved}" if saved else None
        return JobResult(
            job.key,
            None,
            f"{INTERNAL_ERROR} {bug_line(e, culprit(e), where)}\n{tb}",
            getattr(e, "igps_run_dir", None),  # what ran, and the traceback, are kept there
            time.perf_counter() - t0,
        )


def _lost(job: Job, why: str) -> JobResult:
    return JobResult(job.key, None, why, None, 0.0, lost=True)


@dataclass(frozen=True)
class LocalExecutor:
    """A local process pool that survives a worker's death.

    At most ``workers`` jobs are in flight. When a worker dies (the pool breaks, and Python cannot say which
    job killed it), the jobs that were in flight together are each run again alone, in a pool of one: the
    next death then names its job, which alone is charged an attempt. A job is run again up to ``retries``
    times, then reported as a lost run, with how its process ended (an exit code of its own: its code
    ended the process, e.g. a plug-in's ``os._exit``; a signal: killed, SIGKILL often the OOM killer).
    With one worker, jobs run in this process. Workers come from ``pool_context()``; when the consumer stops
    (an interrupt), pending jobs are cancelled and the running ones get SIGTERM, so each finalizes its log
    and marks its run folder interrupted; one that has not ended within ``stop_grace_s`` (a plug-in that
    swallows the stop, a second signal) is killed.
    """

    jobs: int | None = None
    retries: int = 2
    stop_grace_s: float = 10.0

    def in_process(self, n_jobs: int, workers: int) -> bool:
        """Whether ``n_jobs`` jobs given ``workers`` run in this process (one worker, or one job)."""
        return n_jobs <= 1 or min(self.jobs or workers or default_jobs(), n_jobs) <= 1

    def __call__(self, jobs: list[Job], workers: int) -> Iterator[JobResult]:
        """Run ``jobs`` on ``self.jobs or workers`` processes, yielding results as they finish."""
        n = max(1, min(self.jobs or workers or default_jobs(), len(jobs) or 1))
        if self.in_process(len(jobs), workers):
            for job in jobs:
                check_stop()  # a stop noted between two runs (see signals.raise_interrupted)
                yield run_job_guarded(job)
            return
        attempts = {j.key: 0 for j in jobs}
        todo = list(jobs)
        #: in flight together when a worker died: each runs alone next, so that a death names its job
        suspects: list[Job] = []
        while todo or suspects:
            alone = bool(suspects)
            batch, width = (suspects, 1) if alone else (todo, n)
            died: list[Job] = []
            left: list[Job] = []
            processes: dict[int, BaseProcess] = {}
            yield from self._round(batch, width, died, left, processes)
            if alone:
                suspects = left
            else:
                todo = left
            if len(died) > 1:
                suspects += died  # which of them killed its worker is not known: none is charged
                continue
            for job in died:
                attempts[job.key] += 1
                code = _exit_code(processes) if alone else None
                # A process that exited by itself (no signal) did so in the run's own code: it would again.
                if attempts[job.key] > self.retries or (code is not None and code >= 0):
                    tries = f"{attempts[job.key]} attempt{'s' if attempts[job.key] > 1 else ''}"
                    yield _lost(job, f"worker died while running this run ({_how_it_ended(code)}; {tries})")
                else:
                    suspects.append(job)

    def _round(
        self,
        batch: list[Job],
        width: int,
        died: list[Job],
        left: list[Job],
        processes: dict[int, BaseProcess],
    ) -> Iterator[JobResult]:
        """Run ``batch`` on a fresh pool of ``width`` workers until it is done or breaks.

        Fills ``died`` (the jobs in flight when a worker died), ``left`` (those never started) and
        ``processes`` (every worker the pool started, for how a dead one ended).
        """
        pool = ProcessPoolExecutor(
            max_workers=width, mp_context=pool_context(), initializer=_worker_init, initargs=(os.getpid(),)
        )
        with pool:
            queue = list(reversed(batch))
            running: dict[Future, Job] = {}
            broken = False
            try:
                while queue or running:
                    while queue and len(running) < width and not broken:
                        job = queue.pop()
                        try:
                            # A submit may start a worker: whole, so that every worker the fork server made
                            # is one the clean-up below stops and ``with pool`` waits for.
                            with deferred_stop():
                                running[pool.submit(_pool_job, job)] = job
                        except BrokenProcessPool:
                            queue.append(job)
                            broken = True
                        processes.update(getattr(pool, "_processes", None) or {})  # no public API for them
                    if not running:
                        break
                    done, _ = wait(running, return_when=FIRST_COMPLETED)
                    check_stop()
                    for f in done:
                        job = running.pop(f)
                        try:
                            yield f.result()
                        except BrokenProcessPool:
                            broken = True
                            died.append(job)
                left.extend(reversed(queue))
            except BaseException:
                for f in running:
                    f.cancel()
                _stop_workers(list(running), list(processes.values()), self.stop_grace_s)
                raise


def _stop_workers(runs: list[Future], processes: list[BaseProcess], grace_s: float) -> None:
    """SIGTERM every worker: each stops its run (at a control tick, or at once in a plug-in's code).

    Then wait for those runs to report back, for ``grace_s`` at most, and kill every worker still alive if
    one has not: the pool's own shutdown would wait for it without end, and a worker whose plug-in swallows
    the stop would keep the command from ever exiting. A second signal meanwhile ends the wait at once.
    """
    from igps_cli.signals import Interrupted

    for proc in processes:
        if proc.is_alive():
            with contextlib.suppress(ProcessLookupError):
                os.kill(proc.pid, signal.SIGTERM)
    with contextlib.suppress(Interrupted):
        wait(runs, timeout=grace_s)
    if all(f.done() for f in runs):
        return
    for proc in processes:
        if proc.is_alive():
            with contextlib.suppress(ProcessLookupError):
                os.kill(proc.pid, signal.SIGKILL)


def _exit_code(processes: dict[int, BaseProcess]) -> int | None:
    """The exit code of the lone worker of a pool of one that ended (negative: the signal that killed it)."""
    codes = [p.exitcode for p in processes.values() if p.exitcode is not None]
    return codes[-1] if codes else None


def _how_it_ended(code: int | None) -> str:
    """A dead worker's end in words: the signal that killed it, or the exit code its own code chose."""
    if code is None:
        return "killed or out of memory?"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"killed by {name}" + (": out of memory?" if -code == signal.SIGKILL else "")
    return f"its process exited with code {code} mid-run: the run's own code ended it (a plug-in's os._exit?)"


#: The default executor: a local process pool over all cores (frozen, so one instance serves every caller).
LOCAL = LocalExecutor()


@dataclass(frozen=True)
class DaskExecutor:
    """Jobs as Dask tasks: on a running cluster (``scheduler``) or on a LocalCluster sized to this machine.

    A worker that dies is the scheduler's business: it runs the task again elsewhere, up to its
    ``distributed.scheduler.allowed-failures`` (set to ``retries`` for the LocalCluster made here; a running
    cluster keeps its own setting, default 3), then gives up with ``KilledWorker``, which becomes a lost run.
    Runs write their run folders where the worker runs: on a remote cluster ``out_dir`` must be shared, and
    its workers should run with the same igps and library versions (summary.json records them) and with
    ``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False`` (the profiler slows the simulation by ~8 %).
    """

    scheduler: str | None = None
    jobs: int | None = None
    retries: int = 2
    connect_timeout_s: float = 20.0

    def in_process(self, n_jobs: int, workers: int) -> bool:
        """Never: every job runs on a Dask worker."""
        return False

    def check(self) -> None:
        """Before a command makes its folders: a ``scheduler`` must answer as a Dask scheduler with workers.

        A scheduler without any is waited on for ``connect_timeout_s`` (workers started with it join a
        moment later), then refused: a batch sent there would leave batch.json and an empty results/.
        """
        if self.scheduler:
            identity = _check_is_scheduler(self.scheduler, self.connect_timeout_s)
            if not identity.get("n_workers"):
                _wait_for_workers(self.scheduler, self.connect_timeout_s)

    def __call__(self, jobs: list[Job], workers: int) -> Iterator[JobResult]:
        """Submit every job, yield results as they complete (``as_completed``), close what was opened."""
        try:
            import dask  # noqa: F401 - imported here to say it is missing before anything starts
            import distributed  # noqa: F401
        except ImportError as e:  # pragma: no cover - dask is a dependency
            raise ExecutorError(f"--executor dask: {e.name} is not installed") from None
        if not jobs:
            return
        failed, named, log = None, False, None
        try:
            with _dask_log_to_file() as log:
                try:
                    yield from self._run(jobs, workers, log)
                except ExecutorError as e:  # said once the client is closed: its log is complete by then
                    failed = e
            named = failed is not None and log.is_file() and log.stat().st_size > 0
        finally:
            if log is not None and not named:  # a log no message names is litter in the temp folder
                log.unlink(missing_ok=True)
        if failed is not None:
            raise ExecutorError(f"{failed}; distributed's log: {log}" if named else str(failed)) from None

    def _run(self, jobs: list[Job], workers: int, log: Path) -> Iterator[JobResult]:
        """``__call__``, inside ``_dask_log_to_file`` (``log``: its file, for our own workers' log too)."""
        import dask
        from distributed import Client, KilledWorker, LocalCluster, as_completed

        cluster = None
        try:
            if self.scheduler:
                self.check()  # what answers there is a scheduler: Client would wait for ever on anything else
                try:
                    client = Client(self.scheduler, timeout=self.connect_timeout_s, set_as_default=False)
                except (OSError, TimeoutError) as e:
                    raise ExecutorError(f"--scheduler {self.scheduler}: cannot connect ({e})") from None
            else:
                n = max(1, min(self.jobs or workers or default_jobs(), len(jobs)))
                # The workers' sampling profiler (a thread walking every stack each 10 ms) costs a
                # pure-Python simulation loop about 8 % of its time: off, it has no use here.
                settings = {
                    "distributed.scheduler.allowed-failures": self.retries,
                    "distributed.worker.profile.enabled": False,
                }
                start_resource_tracker()  # the nannies' workers register with it: immune to group signals
                # Made whole, the signal acted on once it stands (cut in two, its clean-up ran after the
                # log's redirection ended: INFO lines on the terminal), with SIGINT blocked in the workers
                # it spawns (a Ctrl-C to the group during their imports was a KeyboardInterrupt traceback
                # each; the parent stops them).
                with dask.config.set(settings), deferred_stop(), blocked({signal.SIGINT}):
                    cluster = LocalCluster(
                        n_workers=n,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                        # no dashboard, but the scheduler's HTTP server still took port 8787, and warned
                        # on the terminal when another cluster's dashboard had it: any free port instead
                        scheduler_kwargs={"dashboard_address": ":0"},
                        silence_logs=logging.ERROR,
                    )
                client = Client(cluster, set_as_default=False)
            try:
                # A scheduler without workers would leave the batch waiting for ever (``check`` waited for
                # one already: this is a cluster whose workers left since).
                client.wait_for_workers(1, timeout=self.connect_timeout_s)
            except TimeoutError:
                client.close()
                raise ExecutorError(_no_workers(self.scheduler or "", self.connect_timeout_s)) from None
        except BaseException:
            if cluster is not None:
                cluster.close()
            raise
        done = 0
        try:
            if cluster is not None:  # our own workers only: a shared cluster's signals are its own
                client.register_worker_callbacks(setup=functools.partial(_dask_worker_setup, str(log)))
            # Keys unique per call: two batches on one shared scheduler must never share a task.
            token = secrets.token_hex(4)
            futures = {
                client.submit(_dask_job, job, pure=False, key=f"igps-{token}-{i}-{job.key}"): job
                for i, job in enumerate(jobs)
            }
            try:
                for f in as_completed(futures, loop=client.loop):
                    job = futures[f]
                    try:
                        result = f.result()
                    except KilledWorker as e:
                        result = _lost(job, f"worker died while running this run ({e})")
                    except Exception as e:  # the task never ran: unpicklable, cancelled, cluster gone
                        if getattr(e, "reason", None) == "scheduler-connection-lost":
                            # every run not yet finished is lost with it: one message, not one per run
                            raise ExecutorError(_scheduler_lost(self.scheduler, done, len(jobs))) from None
                        result = _lost(job, f"executor error: {type(e).__name__}: {e}")
                    yield result
                    done += 1
            except BaseException:
                if cluster is not None:
                    _stop_dask_runs(client, list(futures))
                raise
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


#: --jobs at most: a worker is a process with its own simulation (about 200 MB resident), and a sweep
#: starts as many as it has runs in flight; 1024 is beyond any machine's cores, a slip beyond it
MAX_JOBS = 1024


def _no_workers(address: str, waited_s: float) -> str:
    """The refusal of a scheduler without workers: what to start."""
    return (
        f"--scheduler {address}: the scheduler has no workers (waited {waited_s:g} s for one): "
        f"start one with `dask worker {address}`"
    )


def _scheduler_lost(address: str | None, done: int, total: int) -> str:
    """The one line of a scheduler gone mid-sweep: what is kept, and what to do."""
    where = f"--scheduler {address}: the scheduler" if address else "the Dask scheduler"
    return (
        f"{where} went away ({done} of {total} runs had finished and are kept; the same command resumes the "
        "rest on a scheduler that answers)"
    )


#: the loggers distributed configures with a handler of their own on stderr (``distributed.config``)
_DASK_LOGGERS = ("distributed", "tornado", "bokeh")


@contextlib.contextmanager
def _dask_log_to_file() -> Iterator[Path]:
    """While igps's own client runs, distributed's log goes to a file, not under the command's one line.

    A scheduler killed mid-batch had the client log 36 lines of ERROR tracebacks (its reconnection,
    cancelled) on stderr between the runs' messages. The file (``igps-dask-<pid>-<hex>.log`` in the temp
    folder) is made only if something is logged; an ``ExecutorError`` that ends the sweep names it then.
    """
    import tempfile

    path = Path(tempfile.gettempdir()) / f"igps-dask-{os.getpid()}-{secrets.token_hex(2)}.log"
    handler, swapped = _log_dask_to(path)
    try:
        yield path
    finally:
        for logger, handlers in swapped.items():
            logger.handlers[:] = handlers
        handler.close()


def _log_dask_to(path: Path) -> tuple[logging.Handler, dict[logging.Logger, list[logging.Handler]]]:
    """Send distributed's loggers to ``path`` (appended, made at its first record); what to restore."""
    handler = logging.FileHandler(path, delay=True)
    handler.setFormatter(logging.Formatter("%(asctime)s - %(name)s - %(levelname)s - %(message)s"))
    # asyncio has no handler of its own: its "Future exception was never retrieved" (a broadcast to
    # workers that a group's SIGTERM is ending) went to the terminal through logging's last resort
    swapped = {logging.getLogger("asyncio"): logging.getLogger("asyncio").handlers[:]}
    for name, logger in list(logging.Logger.manager.loggerDict.items()):
        if isinstance(logger, logging.Logger) and logger.handlers and name.split(".")[0] in _DASK_LOGGERS:
            swapped[logger] = logger.handlers[:]
    for logger in swapped:
        logger.handlers[:] = [handler]
    return handler, swapped


def make_executor(
    kind: Literal["local", "dask"] = "local",
    *,
    scheduler: str | None = None,
    jobs: int | None = None,
    retries: int = 2,
) -> Execute:
    """The ``execute(jobs, workers)`` callable for ``--executor`` and ``--scheduler``.

    Args:
        kind: ``local`` (a process pool on this machine, the default) or ``dask``.
        scheduler: ``tcp://HOST:8786`` of a running Dask scheduler; without it ``dask`` starts a LocalCluster
            (processes, one thread each: a run is single-threaded physics) and closes it afterwards.
        jobs: number of worker processes (local pool, LocalCluster); default the ``workers`` argument of the
            call, which the commands set to ``--jobs`` or all cores. A running cluster has its own size.
        retries: how often a run whose worker died is run again before it is reported as lost.

    Raises:
        ConfigError: an unknown kind, or a scheduler address with the local executor.
    """
    if kind not in EXECUTORS:
        raise C.ConfigError(f"--executor {kind}: choose from {', '.join(EXECUTORS)}")
    if jobs is not None and jobs < 1:
        raise C.ConfigError(f"--jobs {jobs}: must be at least 1")
    if jobs is not None and jobs > MAX_JOBS:
        raise C.ConfigError(
            f"--jobs {jobs}: more than {MAX_JOBS} worker processes (each holds its own simulation, about "
            "200 MB; a sweep of as many runs would start them all)"
        )
    if kind == "local":
        if scheduler:
            raise C.ConfigError("--scheduler needs --executor dask")
        return LocalExecutor(jobs=jobs, retries=retries)
    if scheduler is not None:
        check_scheduler_address(scheduler)
    return DaskExecutor(scheduler=scheduler, jobs=jobs, retries=retries)


def _check_is_scheduler(address: str, timeout_s: float) -> dict:
    """Ask ``address`` who it is (the scheduler's ``identity``), within ``timeout_s``; ExecutorError if not.

    ``Client`` itself waits for ever on a server that accepts the connection but does not speak Dask's
    protocol (an HTTP server on the port, say: a probe hung until it was killed), and distributed's own
    reading of an HTTP reply asks for a frame of 3 EiB (a MemoryError). A plain look at what the server
    says first (``_not_dask``) tells such a server at once; then one exchange in Dask's protocol, which a
    real scheduler answers in milliseconds. Returns the scheduler's identity (``n_workers`` among it).
    """
    import asyncio

    from distributed.comm import connect

    _check_listening(address, timeout_s)
    scheme, host, port = _split_address(address)
    if scheme == "tcp":
        try:
            what = _not_dask(address, host.removeprefix("[").removesuffix("]"), int(port), timeout_s)
        except OSError as e:  # it stopped listening since: a scheduler going away as it was asked
            raise ExecutorError(f"--scheduler {address}: cannot connect ({e.strerror or e})") from None
        if what is not None:
            raise ExecutorError(
                f"--scheduler {address}: {host}:{port} answers, but not as a Dask scheduler ({what})"
            )

    async def identity() -> object:
        # connect's own timeout says "cannot connect" where nothing listens; the extra second is for a
        # server that accepts but never completes Dask's handshake
        comm = await asyncio.wait_for(connect(address, timeout=timeout_s), timeout_s + 1.0)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await asyncio.wait_for(comm.read(), timeout_s)
        finally:
            comm.abort()

    try:
        answer = asyncio.run(identity())
    except TimeoutError:
        raise ExecutorError(
            f"--scheduler {address}: no answer in Dask's protocol within {timeout_s:g} s "
            "(not a Dask scheduler?)"
        ) from None
    except OSError as e:
        raise ExecutorError(f"--scheduler {address}: cannot connect ({e})") from None
    except Exception:  # something answered, not in Dask's protocol: what distributed made of it is noise
        raise ExecutorError(
            f"--scheduler {address}: {host}:{port} answers, but not as a Dask scheduler"
        ) from None
    if not (isinstance(answer, dict) and answer.get("type") == "Scheduler"):
        kind = answer.get("type") if isinstance(answer, dict) else None
        said = f"a Dask {kind}: give its scheduler's address" if kind else f"it says it is {answer!r:.80}"
        raise ExecutorError(f"--scheduler {address}: not a Dask scheduler ({said})")
    return answer


def _wait_for_workers(address: str, timeout_s: float, poll_s: float = 0.5) -> None:
    """Ask the scheduler for its workers until one has joined; ExecutorError after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        time.sleep(poll_s)
        if _check_is_scheduler(address, timeout_s).get("n_workers"):
            return
    raise ExecutorError(_no_workers(address, timeout_s))


#: how long a server is given to speak first: a Dask scheduler writes its handshake as it accepts
GREETING_S = 5.0


def _first_bytes(host: str, port: int, timeout_s: float, send: bytes = b"", n: int = 16) -> bytes | None:
    """What a server sends first on a new connection (after ``send``): ``n`` bytes or more, if it sends them.

    None: nothing in time; b"": it closed the connection without a word.
    """
    import socket

    with socket.create_connection((host, port), timeout=timeout_s) as sock:
        if send:
            sock.sendall(send)
        sock.settimeout(min(GREETING_S, timeout_s))
        data = b""
        try:
            while len(data) < n:
                chunk = sock.recv(256)
                if not chunk:
                    break
                data += chunk
        except TimeoutError:
            return data or None
        except OSError:  # reset: as good as closed
            pass
        return data


def _greets_as_dask(data: bytes) -> bool:
    """Whether ``data`` starts as Dask's TCP framing does: a small byte count, then a small frame count."""
    if len(data) < 16:
        return False
    total, frames = int.from_bytes(data[:8], "little"), int.from_bytes(data[8:16], "little")
    return 0 < total < 1 << 24 and 0 < frames < 1 << 10


def _not_dask(address: str, host: str, port: int, timeout_s: float) -> str | None:
    """What answers at ``host:port`` when it does not greet as a Dask server does; None when it does.

    A Dask scheduler (or worker) sends its handshake as soon as it accepts a connection. A server that
    says nothing waits for its client to speak first, as HTTP does: it is asked as HTTP then, so that the
    message can say that a dashboard's port (8787) was given for the scheduler's (8786).

    Raises:
        ExecutorError: the server closed the connection at once and nothing listens there any more (a
            scheduler that stopped as it was asked).
    """
    data = _first_bytes(host, port, timeout_s)
    if data is None:
        reply = _first_bytes(host, port, timeout_s, send=b"HEAD / HTTP/1.0\r\n\r\n")
        if reply and _greets_as_dask(reply):  # a scheduler slower to greet than GREETING_S
            return None
        if reply and reply.startswith(b"HTTP/"):
            return "an HTTP server: a Dask dashboard? a scheduler listens on port 8786 unless told otherwise"
        return f"it said nothing within {GREETING_S:g} s, where a Dask scheduler greets at once"
    if _greets_as_dask(data):
        return None
    if not data:
        import socket

        try:  # a scheduler that stopped as it was asked is not "no scheduler": say that it went away
            socket.create_connection((host, port), timeout=timeout_s).close()
        except OSError:
            raise ExecutorError(
                f"--scheduler {address}: cannot connect (it closed the connection, and nothing listens "
                "there any more: the scheduler stopped?)"
            ) from None
        return "it closed the connection without a word"
    text = data.decode("ascii", "replace").splitlines()[0] if data.strip() else repr(data)
    return f"it says {text.strip()!r:.60}"


#: how long a refused connection is tried again: a scheduler started just before the command (``dask
#: scheduler &`` in a job script) binds its port within a few seconds of its imports on a busy 2-core machine
REFUSED_GRACE_S = 5.0


def _check_listening(address: str, timeout_s: float) -> None:
    """One plain TCP connect to a ``tcp://`` or ``tls://`` address; ExecutorError soon if it cannot be.

    distributed's ``connect`` retries a refused connection and an unknown host name until its timeout, so a
    mistyped port or host answered "cannot connect" only after the whole 20 s. An unknown host is final at
    once; a refused connection is tried again for ``REFUSED_GRACE_S`` only (a scheduler still starting), and
    the message says which of the two it was. Other schemes are left to distributed.
    """
    import socket

    scheme, host, port = _split_address(address)
    if scheme not in ("tcp", "tls"):
        return
    host = host.removeprefix("[").removesuffix("]")  # an IPv6 literal
    grace_s = min(REFUSED_GRACE_S, timeout_s)
    give_up = time.monotonic() + grace_s
    while True:
        try:
            socket.create_connection((host, int(port)), timeout=timeout_s).close()
            return
        except socket.gaierror as e:
            why = f"no host {host!r}: {e.strerror}"
        except ConnectionRefusedError:
            if time.monotonic() < give_up:
                time.sleep(0.2)
                continue
            why = f"connection refused: nothing listens on port {port} (tried for {grace_s:g} s)"
        except TimeoutError:
            why = f"no answer within {timeout_s:g} s"
        except OSError as e:
            why = e.strerror or str(e)
        raise ExecutorError(f"--scheduler {address}: cannot connect ({why})")


#: the address schemes of distributed's comms (``distributed.comm.registry.backends``), named here so that
#: a mistyped address is refused at once, without importing distributed (half a second) or waiting for its
#: connect timeout (a malformed address raised a ValueError only after 40 s)
DASK_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx", "inproc")


def _split_address(address: str) -> tuple[str, str, str]:
    """``[scheme://]HOST:PORT`` as distributed reads it: (scheme, host, port), tcp when no scheme is given.

    Host or port is "" where the address has none; ``check_scheduler_address`` says what is missing.
    """
    scheme, sep, location = address.partition("://")
    if not sep:
        scheme, location = "tcp", address
    host, _, port = location.rpartition(":")
    return scheme, host, port


def check_scheduler_address(address: str) -> None:
    """``[scheme://]HOST:PORT`` as distributed reads it (no scheme: tcp); ConfigError naming the option."""
    if not address.strip():
        raise C.ConfigError("--scheduler: empty address")
    scheme, host, port = _split_address(address)
    if scheme not in DASK_SCHEMES:
        raise C.ConfigError(
            f"--scheduler {address}: '{scheme}' is not an address scheme of Dask "
            f"({', '.join(DASK_SCHEMES)}); a scheduler listens at tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786"
        )
    if scheme == "inproc":
        return
    if host and port.isdigit() and not 0 < int(port) < 65536:
        raise C.ConfigError(f"--scheduler {address}: port {port} is out of range (1 to 65535)")
    if not host or not port.isdigit():
        raise C.ConfigError(
            f"--scheduler {address}: expected {scheme}://HOST:PORT, e.g. tcp://127.0.0.1:8786"
        )
