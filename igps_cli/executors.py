"""Where runs execute: one job per run, on a local process pool (default) or elsewhere.

Every run is a plain, picklable ``Job`` (the scenario as data plus where to write), executed by ``run_job``
in a worker; the same job gives the same numbers in any process, so results depend neither on the executor
nor on the number of workers.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

from igps_cli import config as C
from igps_cli.errors import IgpsError


@dataclass(frozen=True)
class Job:
    """One run: a key for the results, the scenario as data, and the parent folder of its run folder."""

    key: str
    scenario: dict
    out_dir: str | None
    source: str = "job"


@dataclass(frozen=True)
class JobResult:
    """The summary of a finished run, or the error that stopped it."""

    key: str
    summary: dict | None
    error: str | None
    run_dir: str | None
    wall_s: float


def run_job(job: Job) -> JobResult:
    """Run one job (in a worker process): validate, run, summarize. Domain errors become results."""
    from igps_cli.runner import run_scenario

    t0 = time.perf_counter()
    try:
        cfg = C.validate_dict(job.scenario, job.source)
        r = run_scenario(
            cfg, out_dir=Path(job.out_dir) if job.out_dir else None, write=job.out_dir is not None
        )
        return JobResult(
            job.key, r.summary, None, str(r.run_dir) if r.run_dir else None, time.perf_counter() - t0
        )
    except IgpsError as e:
        return JobResult(job.key, None, str(e), None, time.perf_counter() - t0)


def default_jobs() -> int:
    """All cores of the machine."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def run_local(jobs: list[Job], workers: int) -> Iterator[JobResult]:
    """Run jobs on a local process pool, yielding results as they finish (any order)."""
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield run_job(job)
        return
    # spawn, not fork: pybullet and OMPL hold process-wide state that a fork would share.
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=get_context("spawn")) as pool:
        pending: set[Future] = {pool.submit(run_job, j) for j in jobs}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    yield f.result()
        except BaseException:
            for f in pending:
                f.cancel()
            raise
