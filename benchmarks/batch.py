"""The batch's parallel efficiency: the process pool against serial runs, and Dask against the pool."""

from __future__ import annotations

import logging
import math
import tempfile
import time
from pathlib import Path

from igps_cli import config as C
from igps_cli.experiments.batch import Matrix, plan_batch, run_batch
from igps_cli.experiments.executors import Execute, make_executor

#: The ci scenarios slowed down so that a run takes a few seconds of wall time, as real batches' runs do.
BENCH_SPEED_M_S = 0.0075


def bench_batch(
    n_runs: int = 8, jobs: int = 2, speed_m_s: float = BENCH_SPEED_M_S, repeats: int = 2
) -> dict[str, float]:
    """Parallel efficiency of the process pool, and the overhead of Dask against it, on the same runs.

    ``n_runs`` scenarios (configs/ci over seeds, slowed to a few seconds a run, expectations off) run:

    - ``serial``: jobs=1, in this process, as ``--jobs 1`` does (its first run pays the imports);
    - ``pool``: the process pool with ``jobs`` workers, the first pool of this process (it starts the
      fork server and its imports), as every ``igps batch`` invocation does;
    - ``dask``: ``--executor dask``, a LocalCluster started and closed by the executor;
    - ``pool_warm`` and ``dask_warm``: the steady state, a pool whose fork server is up against a running
      LocalCluster whose workers have imported igps (``--scheduler`` on a long-lived cluster), measured
      alternately ``repeats`` times each and the fastest kept, so that a noisy neighbour on a shared
      machine does not decide the comparison.

    The speed-up compares what a user waits for (serial vs pool); the per-run overhead of Dask compares the
    steady states (dask_warm vs pool_warm), the one-off cost of a LocalCluster is ``dask`` vs ``pool``.

    Returns:
        Wall times (s) and mean run times inside the workers (s) of each, the speed-up and parallel
        efficiency, Dask's overheads (fraction of the pool's wall time, seconds per run), and whether all
        executors gave identical metrics (1.0) or not (0.0).
    """
    import dask
    from distributed import Client, LocalCluster

    ci = sorted((C.REPO_ROOT / "configs" / "ci").glob("*.yaml"))
    seeds = tuple(range(1, 1 + math.ceil(n_runs / max(1, len(ci)))))
    plan = plan_batch(
        ci,
        matrix=Matrix((("seed", seeds),)),
        overrides={"trajectory.max_tool_speed_m_s": speed_m_s, "expect": None},
    )[:n_runs]
    out: dict[str, float] = {"runs": float(len(plan)), "jobs": float(jobs)}
    metrics: dict[str, list] = {}

    def measure(name: str, workers: int, execute: Execute) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            res = run_batch(plan, out_dir=Path(tmp), jobs=workers, execute=execute)
        if res.errors:
            raise RuntimeError(f"bench_batch: {res.errors} run(s) failed on the {name} executor")
        out[f"{name}_wall_s"] = res.wall_s
        out[f"{name}_run_s"] = sum(r.wall_s for r in res.records) / len(res.records)
        metrics[name] = [r.summary.metrics for r in res.records]

    measure("serial", 1, make_executor("local", jobs=1))
    measure("pool", jobs, make_executor("local", jobs=jobs))
    measure("dask", jobs, make_executor("dask", jobs=jobs))
    t0 = time.perf_counter()
    with (
        dask.config.set({"distributed.worker.profile.enabled": False}),
        LocalCluster(
            n_workers=jobs,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
    ):
        with Client(cluster, set_as_default=False) as client:
            client.wait_for_workers(jobs, timeout=60)
            client.run(exec, "import igps_cli.runner")  # returns None: a module cannot travel back
        out["dask_cluster_start_s"] = time.perf_counter() - t0
        warm: dict[str, list[tuple[float, float]]] = {"pool_warm": [], "dask_warm": []}
        running = make_executor("dask", scheduler=cluster.scheduler_address, jobs=jobs)
        for _ in range(max(1, repeats)):
            for name, execute in (("pool_warm", make_executor("local", jobs=jobs)), ("dask_warm", running)):
                measure(name, jobs, execute)
                warm[name].append((out[f"{name}_wall_s"], out[f"{name}_run_s"]))
        for name, values in warm.items():
            out[f"{name}_wall_s"], out[f"{name}_run_s"] = min(values)
    out["speedup_jobs2_vs_jobs1"] = out["serial_wall_s"] / out["pool_wall_s"]
    out["parallel_efficiency"] = out["speedup_jobs2_vs_jobs1"] / jobs
    for name, ref in (("dask", "pool"), ("dask_warm", "pool_warm")):
        extra = out[f"{name}_wall_s"] - out[f"{ref}_wall_s"]
        out[f"{name}_overhead_fraction"] = extra / out[f"{ref}_wall_s"]
        out[f"{name}_overhead_per_run_s"] = extra * jobs / len(plan)
    first = metrics["serial"]
    out["same_numbers"] = float(all(m == first for m in metrics.values()))
    return out
