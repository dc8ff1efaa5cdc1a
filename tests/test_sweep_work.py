"""Where a sweep's work runs: the filter's properties as executor jobs, and the pool's fork server early."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import SHORT, write_yaml

from igps_cli import config as C
from igps_cli.cli import _pool_ahead
from igps_cli.config import load_config
from igps_cli.estimation import filter as E
from igps_cli.estimation.models import build_filter_model
from igps_cli.estimation.properties import filter_properties, sensor_schedule, settle_time
from igps_cli.experiments.executors import Job, make_executor, run_job
from igps_cli.experiments.tuning import _properties_path, point_config, run_points, tune_folder
from igps_cli.io.run_folder import read_json
from igps_cli.names import ENCODER, IGPS

REPO = Path(__file__).resolve().parent.parent
TUNE = {**SHORT, "strategy": "joint_loop", "kf": {"model": "bias"}}


def _drive(model, schedule, steps, truth, history):
    """The filter fed from step 0 by ``truth`` (the straightforward form: one drive, nothing shared)."""
    est = E.Estimator(model, history_steps=history)
    arrivals: dict[int, list] = {}
    out = np.zeros((steps, 6))
    for k in range(steps):
        for name, (every, delay) in schedule.items():
            if k % every == 0:
                arrivals.setdefault(k + delay, []).append((name, k, np.array(truth(k, name), dtype=float)))
        est.advance(k)
        for name, taken, z in arrivals.pop(k, []):
            est.add(name, taken, z)
        out[k] = est.output()[0][:6]
    return out


def _reference_properties(cfg: C.ScenarioConfig) -> dict[str, float]:
    """filter_properties without the shared rest before the steps: three independent drives."""
    from dataclasses import replace

    dt = 1.0 / cfg.controller.rate_hz
    model = build_filter_model(cfg.kf, dt)
    schedule = sensor_schedule(cfg, dt)
    history = max(2, max(d for _, d in schedule.values()) + 2)
    r = {ENCODER: np.broadcast_to(cfg.kf.r_encoder, 6), IGPS: np.broadcast_to(cfg.kf.r_igps, 6)}
    rng = np.random.default_rng(0)
    n_static = int(8.0 / dt)
    noise = {s: rng.normal(0.0, 1.0, (n_static, 6)) * np.sqrt(r[s]) for s in r}
    static = _drive(model, schedule, n_static, lambda k, s: noise[s][k], history)
    n_warm, n_step = int(5.0 / dt), int(10.0 / dt)
    zero = replace(model, x0=np.zeros(model.n))

    def step(k, s, only=None):
        return np.ones(6) if k >= n_warm and (only is None or s == only) else np.zeros(6)

    both = _drive(zero, schedule, n_warm + n_step, step, history)[n_warm:]
    only_ee = _drive(zero, schedule, n_warm + n_step, lambda k, s: step(k, s, IGPS), history)[n_warm:]
    return {
        "output_std_rad": float(static[n_static // 2 :].std(axis=0).max()),
        "response_time_s": settle_time(both, dt),
        "offset_response_s": settle_time(only_ee, dt),
    }


@pytest.mark.parametrize("point", [{"model": "bias", "q_bias": 1e-8}, {"model": "thesis", "q": 1e-8}])
def test_branching_the_rest_gives_the_independent_drives_to_the_bit(tmp_path, point):
    # The two step responses share their rest: filtered once, then the filter is copied. A copy whose
    # views still pointed at the original's arrays (the block-H update) would give other numbers here.
    cfg = point_config(load_config(write_yaml(tmp_path / "t.yaml", TUNE)), point)
    assert filter_properties(cfg) == _reference_properties(cfg)


def test_a_properties_job_computes_in_the_worker_what_the_parent_would(tmp_path):
    cfg = point_config(load_config(write_yaml(tmp_path / "t.yaml", TUNE)), {"model": "bias", "q_bias": 1e-9})
    data = cfg.model_dump(mode="json", exclude_unset=True)
    r = run_job(Job("p", data, None, task="filter_properties"))
    assert r.error is None and r.summary is None
    assert r.values == filter_properties(cfg)


def test_run_points_leaves_every_points_properties_from_the_pool(tmp_path):
    cfg = load_config(write_yaml(tmp_path / "t.yaml", TUNE))
    folder = tune_folder(cfg, tmp_path / "out")
    points = [{"model": "bias", "q_bias": q} for q in (1e-9, 1e-7)]
    seen: list[str] = []
    done, computed = run_points(
        cfg,
        points,
        (1,),
        folder,
        jobs=2,
        execute=make_executor("local", jobs=2),
        on_result=lambda r: seen.append(r.key),
        properties=True,
    )
    assert computed == 2 and len(done) == 2 and len(seen) == 2  # the property jobs are not runs
    for point in points:
        assert read_json(_properties_path(cfg, point, folder)) == filter_properties(point_config(cfg, point))
    # Nothing left to do: neither runs nor properties are computed again.
    _, again = run_points(cfg, points, (1,), folder, jobs=2, execute=make_executor("local", jobs=2))
    assert again == 0


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["batch", "configs/ci", "--jobs", "2"], True),
        (["batch", "configs/ci", "--jobs=2"], True),
        (["tune-kf", "s.yaml", "--q", "1e-9:1e-7:3", "--jobs", "2"], True),
        (["compare", "s.yaml", "--jobs", "4"], True),
        (["budget", "s.yaml", "--jobs", "2"], True),
        (["batch", "configs/ci", "--jobs", "1"], False),
        (["batch", "configs/ci", "--jobs=1"], False),
        (["batch", "configs/ci", "--jobs"], False),
        (["batch", "configs/ci", "--jobs", "two"], False),
        (["batch", "configs/ci", "--jobs", "0"], False),
        (["batch", "configs/ci", "--jobs", "2", "--executor", "dask"], False),
        (["batch", "configs/ci", "--jobs", "2", "--scheduler", "tcp://h:8786"], False),
        (["batch", "--help"], False),
        (["run", "configs/joint_traj.yaml"], False),
        (["validate", "s.yaml", "--jobs", "2"], False),
        ([], False),
    ],
)
def test_the_fork_server_starts_before_typer_only_for_a_local_pool(args, expected):
    assert _pool_ahead(args) is expected


def test_without_jobs_the_pool_is_ahead_on_a_machine_with_cores():
    from igps_cli.experiments.pool_server import default_jobs

    assert _pool_ahead(["batch", "configs/ci"]) is (default_jobs() > 1)


_THREADS_AFTER = """
import sys
sys.argv = ["igps", *sys.argv[1:]]
from igps_cli.cli import main
try:
    main()
except SystemExit:
    pass
import numpy as np
a = np.random.default_rng(0).random((400, 400))
a @ a  # large enough for OpenBLAS to use every thread it has
print([line.split()[1] for line in open("/proc/self/status") if line.startswith("Threads")][0])
"""


def _threads(*args: str, env: dict[str, str]) -> int:
    proc = subprocess.run(
        [sys.executable, "-c", _THREADS_AFTER, *args], capture_output=True, text=True, env=env, check=True
    )
    return int(proc.stdout.split()[-1])


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="thread count read from /proc")
def test_igps_runs_numpy_on_one_blas_thread_unless_the_user_sets_one():
    # OpenBLAS's idle workers spin after a threaded call: beside another run of a sweep they take its CPU.
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    plain = _threads("--help", env={**env, "OPENBLAS_NUM_THREADS": "2"})
    if plain < 2:
        pytest.skip("this numpy's BLAS starts no threads of its own")
    assert _threads("validate", str(REPO / "configs" / "joint_traj.yaml"), env=env) == 1
    # the user's own setting is kept
    assert (
        _threads(
            "validate", str(REPO / "configs" / "joint_traj.yaml"), env={**env, "OPENBLAS_NUM_THREADS": "2"}
        )
        == 2
    )


@pytest.mark.parametrize(
    ("executor_jobs", "n_jobs", "workers", "here"),
    [
        (None, 1, 2, True),  # one job: no pool is worth starting
        (None, 3, 1, True),  # one worker: the jobs run in this process
        (None, 3, 2, False),
        (1, 3, 2, True),  # --jobs 1 on the executor wins over the command's workers
        (2, 3, 1, False),
        (None, 0, 2, True),  # nothing to run
    ],
)
def test_the_local_executor_says_where_jobs_run(executor_jobs, n_jobs, workers, here):
    from igps_cli.experiments.executors import DaskExecutor, LocalExecutor

    assert LocalExecutor(jobs=executor_jobs).in_process(n_jobs, workers) is here
    assert DaskExecutor(jobs=executor_jobs).in_process(n_jobs, workers) is False


_PLOT_PROBE = """
import sys, threading
from igps_cli.experiments.executors import DaskExecutor, LocalExecutor
from igps_cli.experiments.plot_imports import import_plotting_meanwhile
executors = {"local": LocalExecutor(), "dask": DaskExecutor(), "plain": lambda jobs, workers: iter(())}
executor = executors[sys.argv[1]]
import_plotting_meanwhile(executor, int(sys.argv[2]), int(sys.argv[3]))
for t in threading.enumerate():
    if t.name == "igps-import-matplotlib":
        t.join()
print("matplotlib.figure" in sys.modules, "matplotlib.backends.backend_agg" in sys.modules)
"""


@pytest.mark.parametrize(
    ("executor", "n_jobs", "workers", "imported"),
    [
        ("local", 4, 2, True),  # a pool runs the jobs: the parent imports the plot's modules meanwhile
        ("dask", 4, 2, True),
        ("local", 1, 2, False),  # the one run is in this process: no thread beside its toppra import
        ("local", 4, 1, False),
        ("local", 0, 2, False),  # nothing runs (a resumed sweep): the plot imports them itself
        ("plain", 4, 2, False),  # an executor that cannot say where it runs: assumed here
    ],
)
def test_the_plot_modules_are_imported_beside_workers_only(executor, n_jobs, workers, imported):
    r = subprocess.run(
        [sys.executable, "-c", _PLOT_PROBE, executor, str(n_jobs), str(workers)],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
    )
    assert r.stdout.split() == [str(imported)] * 2, r.stderr
