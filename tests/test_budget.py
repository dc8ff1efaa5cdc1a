"""``igps budget``: each source's share of the residual error, on real closed-loop runs."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import IGPS, SHORT, invoke, write_yaml

from igps_cli.config import load_config
from igps_cli.experiments.budget import SOURCES, plan, run_budget
from igps_cli.io.run_folder import dumps
from igps_cli.runner import run_scenario

#: A perfect robot and a noiseless, instant iGPS, with exactly two errors whose effect is known.
#: The line runs along y with the tool pointing down, so x and z are both across the line:
#:   frame_calibration: the controller believes the sensor frame 1 mm off in x, so joint_traj moves the
#:     true tool 1 mm the other way -> about 1 mm of path error, along x;
#:   tool_offset: the probes' tool0 is believed 0.5 mm off along the tool's z (the base's -z), so the
#:     true tool ends 0.5 mm off along z.
#: Alone they leave 1.0 and 0.5 mm; together sqrt(1 + 0.25) = 1.118 mm, and they are orthogonal, so the
#: root-sum-square of the "alone" residuals is the full one.
TOY = {
    **SHORT,
    "strategy": "joint_traj",
    "robot": {"urdf": SHORT["robot"]["urdf"], "payload_kg": 0.0, "errors": {"stiffness_nm_per_rad": None}},
    "sensors": {
        "encoder": {"noise_rad": 0.0, "velocity_noise_rad_s": 0.0},
        "igps": {
            "position_noise_mm": 0.0,
            "orientation_noise_deg": 0.0,
            "latency_s": 0.0,
            "ik_delay_s": 0.0,
            "stamp": "sampled",
            "dynamic_lag_s": 0.0,
            "calibration_sigma_mm": 0.0,
            "calibration_sigma_deg": 0.0,
            "tool_offset_sigma_mm": 0.0,
            "tool_offset_sigma_deg": 0.0,
            "calibration_error_mm": [1.0, 0.0, 0.0],
            "tool_offset_error_mm": [0.0, 0.0, 0.5],
        },
    },
    "trajectory": {**SHORT["trajectory"], "correction_hold_s": 1.0},  # converged before the motion
}


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("budget")
    cfg = load_config(write_yaml(tmp / "toy.yaml", TOY))
    return cfg, run_budget(cfg, jobs=2, out_dir=tmp / "out")


def test_the_toy_budget_has_its_known_contributions(toy):
    cfg, result = toy
    by_name = {s.name: s for s in result.sources}
    assert [s.name for s in result.sources if s.active] == ["frame_calibration", "tool_offset"]
    assert result.full.path_rms_mm == pytest.approx(math.hypot(1.0, 0.5), rel=0.05)
    assert by_name["frame_calibration"].removed.path_rms_mm == pytest.approx(0.5, rel=0.05)
    assert by_name["tool_offset"].removed.path_rms_mm == pytest.approx(1.0, rel=0.05)
    assert by_name["frame_calibration"].alone.path_rms_mm == pytest.approx(1.0, rel=0.05)
    assert by_name["tool_offset"].alone.path_rms_mm == pytest.approx(0.5, rel=0.05)
    assert result.rss_alone_mm == pytest.approx(result.full.path_rms_mm, rel=0.05)
    assert result.all_removed.path_rms_mm < 0.05  # the controller's own floor on this path
    data = json.loads((result.out_dir / "budget.json").read_text())
    assert set(data) >= {"scenario", "strategy", "full", "all_removed", "sources"}
    assert {"name", "active", "removed", "alone"} <= set(data["sources"][0])
    assert {"path_rms_mm", "path_max_mm", "sensor_path_rms_mm"} <= set(data["full"])
    # ... and the file holds the numbers measured, each under its own name
    assert (data["scenario"], data["strategy"]) == (cfg.name, "joint_traj")
    assert data["full"]["path_rms_mm"] == result.full.path_rms_mm
    assert data["all_removed"]["path_rms_mm"] == result.all_removed.path_rms_mm
    assert [s["name"] for s in data["sources"]] == [s.name for s in result.sources]
    stored = {s["name"]: s for s in data["sources"]}
    for name, removed, alone in (("frame_calibration", 0.5, 1.0), ("tool_offset", 1.0, 0.5)):
        assert stored[name]["active"] is True
        assert stored[name]["removed"]["path_rms_mm"] == pytest.approx(removed, rel=0.05)
        assert stored[name]["alone"]["path_rms_mm"] == pytest.approx(alone, rel=0.05)
    assert all(stored[s.name]["removed"] is None for s in result.sources if not s.active)
    assert (result.out_dir / "budget.png").stat().st_size > 10_000


def test_a_source_the_scenario_does_not_have_costs_no_run_and_reports_none(toy):
    cfg, result = toy
    full = run_scenario(cfg, write=False).metrics
    assert full.path_rms_mm == result.full.path_rms_mm  # the budget's "full" is the scenario's own run
    inactive = {"backlash", "payload", "dropouts_and_faults"}
    assert inactive <= {s.name for s in SOURCES if not s.active(cfg)}
    runs = plan(cfg, SOURCES)
    # the full run, the floor, and a "removed" and an "alone" run for each of the two active sources only
    assert set(runs) == {"full", "all_removed"} | {
        f"{kind}:{name}" for kind in ("removed", "alone") for name in ("frame_calibration", "tool_offset")
    }
    assert result.computed == len(runs) * len(result.seeds)
    for s in result.sources:
        if s.name in inactive:
            assert (s.active, s.removed, s.alone) == (False, None, None), s.name


def test_full_equals_igps_run_to_the_last_digit(tmp_path):
    path = write_yaml(tmp_path / "toy.yaml", TOY)
    r = invoke("run", str(path), "--json", "--quiet", "--out", str(tmp_path / "r"))
    b = invoke(
        "budget", str(path), "--sources", "tool_offset", "--json", "--quiet", "--out", str(tmp_path / "b")
    )
    assert r.returncode == 0 and b.returncode == 0, r.stderr + b.stderr
    run_metrics, budget = json.loads(r.stdout)["metrics"], json.loads(b.stdout)
    assert budget["full"]["path_rms_mm"] == run_metrics["path_rms_mm"]
    assert budget["full"]["path_max_mm"] == run_metrics["path_max_mm"]
    assert [s["name"] for s in budget["sources"]] == ["tool_offset"]


def test_bad_sources_exit_2_before_anything_runs(tmp_path):
    path = write_yaml(tmp_path / "toy.yaml", TOY)
    r = invoke("budget", str(path), "--sources", "tool_offset,wind", "--out", str(tmp_path / "b"))
    assert r.returncode == 2 and "unknown source 'wind'" in r.stderr and "Traceback" not in r.stderr
    r = invoke("budget", str(path), "--sources", "backlash", "--out", str(tmp_path / "b"))
    assert r.returncode == 2 and f"{path}: none of the sources is active" in r.stderr  # the file, not a name
    assert not (tmp_path / "b").exists()


def test_an_interrupted_budget_resumes_to_the_same_result(tmp_path, toy):
    path = write_yaml(tmp_path / "toy.yaml", TOY)
    runs = tmp_path / "i" / "budget-short-joint_traj" / "runs"
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    args = [*IGPS, "budget", str(path), "--jobs", "1", "--quiet", "--out", str(tmp_path / "i")]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (runs.is_dir() and any(runs.iterdir())):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    stamps = {p: p.stat().st_mtime_ns for p in runs.iterdir()}
    n_runs = len(plan(load_config(path), SOURCES))
    assert 1 <= len(stamps) < n_runs
    r = invoke("budget", str(path), "--json", "--quiet", "--out", str(tmp_path / "i"))
    assert r.returncode == 0, r.stderr
    # resumed: the kept runs were not run again, the others were
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps and len(list(runs.iterdir())) == n_runs
    _, fresh = toy  # the same budget, run from nothing (the module's)
    assert json.loads(r.stdout) == json.loads(dumps(fresh.to_dict()))  # as budget --json prints it


def test_the_same_budget_on_a_dask_cluster(toy, tmp_path):
    from igps_cli.experiments.executors import make_executor

    cfg, local = toy
    execute = make_executor("dask", jobs=2)
    picked = tuple(s for s in SOURCES if s.name == "tool_offset")
    on_dask = run_budget(cfg, sources=picked, jobs=2, out_dir=tmp_path, execute=execute)
    assert on_dask.full == local.full and on_dask.all_removed == local.all_removed
    assert on_dask.sources[0].removed == next(s for s in local.sources if s.name == "tool_offset").removed


@pytest.mark.parametrize(
    ("scenario", "strategy"), [("ci/pre_plan.yaml", None), ("thesis_ur5.yaml", "joint_traj")]
)
def test_with_every_source_removed_only_the_controllers_floor_is_left(scenario, strategy):
    # pre_plan found a missing source here: its joint moves between targets leave the line by 1.6 mm
    # on a perfect robot, which is now the registry's pre_plan_joint_moves.
    from conftest import CONFIGS

    cfg = load_config(CONFIGS / scenario, {"strategy": strategy} if strategy else None)
    floor = run_scenario(plan(cfg, SOURCES)["all_removed"], write=False).metrics
    assert floor.path_rms_mm <= 0.05


def test_the_budget_plot_uses_its_width():
    """budget.png drew the full RMS as a line on the bars' axis: it stretched the axis to 1.3 mm for bars
    of at most 0.53 mm, and half the plot was empty."""
    from igps_cli.experiments.budget import BudgetResult, Measures, SourceResult, budget_figure

    rows = [
        ("sensor_latency", 0.778, 0.004),
        ("kinematic_errors", 1.214, 0.519),
        ("joint_flexibility", 1.411, 0.164),
    ]
    sources = tuple(SourceResult(n, n, True, Measures(r, 2 * r), Measures(a, 2 * a)) for n, r, a in rows)
    result = BudgetResult(
        "s", "joint_traj", (1,), Measures(1.305, 4.4), Measures(0.004, 0.01), sources, Path("."), 0
    )
    fig = budget_figure(result)
    assert "full 1.305 mm RMS" in fig.get_suptitle() and "0.004 mm" in fig.get_suptitle()
    for ax in fig.axes:
        lo, hi = ax.get_xlim()
        ends = [p.get_x() + p.get_width() for p in ax.patches] + [p.get_x() for p in ax.patches]
        assert (max(ends) - min(0.0, min(ends))) / (hi - lo) > 0.7, (ax.get_title(), lo, hi, ends)
        assert ax.get_legend() is None  # the panels' titles say what their bars are


def test_failed_runs_are_listed_in_the_plan_order_whatever_order_they_finish_in(tmp_path):
    """Which run of a pool finishes first depends on the machine's load; the error it makes must not."""
    from igps_cli.experiments.budget import RunsFailed
    from igps_cli.experiments.executors import JobResult

    cfg = load_config(write_yaml(tmp_path / "toy.yaml", TOY))

    def failing(order):
        def execute(jobs, workers):
            yield from (JobResult(j.key, None, f"{j.key} diverged", None, 0.0) for j in order(jobs))

        return execute

    messages = []
    for order in (list, lambda jobs: list(reversed(jobs))):
        with pytest.raises(RunsFailed) as e:
            run_budget(cfg, jobs=2, out_dir=tmp_path / "out", execute=failing(order))
        messages.append(str(e.value))
    assert messages[0] == messages[1] and messages[0].count("diverged") > 1
