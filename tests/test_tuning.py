"""igps tune-kf: sweep parsing, the filter's properties, grid runs that resume, search, measuring R."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import SHORT, invoke, write_yaml
from typer.testing import CliRunner

from igps_cli.cli import app
from igps_cli.config import load_config
from igps_cli.errors import ConfigError
from igps_cli.experiments.tuning import (
    filter_properties,
    make_grid,
    measure_r,
    parse_sweep,
    point_config,
    tune_grid,
    tune_search,
)

runner = CliRunner()
TUNE = {**SHORT, "strategy": "joint_loop", "kf": {"model": "bias"}}


def test_parse_sweep_forms():
    assert parse_sweep("1e-9:1e-3:7", "q") == [1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3]
    assert parse_sweep("1e-6,2e-6", "q") == [1e-6, 2e-6]
    assert parse_sweep([3e-7], "q") == [3e-7]
    for bad, msg in (
        ("1e-9:1e-3:0", "n >= 1"),
        ("", "empty"),
        ("-1e-6", "positive"),
        ("1e-9:-1:3", "positive"),
        ("a:b:c", "expected lo:hi:n"),
        ("nan", "positive and finite"),
        ("1e-9:1e-3:3:4", "three fields"),
        ("1e-9,,1e-8", "empty item"),
    ):
        with pytest.raises(ConfigError, match=msg):
            parse_sweep(bad, "--q")


@pytest.mark.parametrize(
    ("sweep", "message"),
    [
        ("1e-9:abc:3", "expected lo:hi:n"),
        ("1e-9:1e-3:0", "expected lo:hi:n with n >= 1"),
        ("1e-6,x", "expected numbers"),
        ("1e-9,,1e-8", "1e-9,,1e-8: an empty item"),  # the field heads the message, once
        ("1e-9,1e-9", "1e-9 listed twice"),
    ],
)
def test_validate_reads_a_tune_section_as_tune_kf_does(tmp_path, sweep, message):
    """A mistake in the file's tune: strings is found by igps validate, naming the file and the field."""
    path = write_yaml(tmp_path / "t.yaml", {**TUNE, "tune": {"q": sweep}})
    r = invoke("validate", str(path))
    assert r.returncode == 2 and f"{path}: tune.q: {message}" in r.stderr, r.stderr
    ok = write_yaml(tmp_path / "ok.yaml", {**TUNE, "tune": {"q": "1e-9:1e-3:5", "q_bias": "1e-9,1e-8"}})
    assert invoke("validate", str(ok)).returncode == 0


def test_lower_q_lowers_output_deviation_and_slows_the_response(tmp_path):
    # The thesis's finding (5.2.4), on the filter alone.
    cfg = load_config(write_yaml(tmp_path / "t.yaml", TUNE))
    props = [filter_properties(point_config(cfg, {"model": "thesis", "q": q})) for q in (1e-10, 1e-8, 1e-6)]
    std = [p["output_std_rad"] for p in props]
    resp = [p["response_time_s"] for p in props]
    assert std[0] < std[1] < std[2]
    assert resp[0] > resp[1] >= resp[2]
    # Larger R (for a fixed Q) does the same.
    wide = filter_properties(point_config(cfg, {"model": "thesis", "q": 1e-8, "r_encoder": 1e-8}))
    assert wide["response_time_s"] > resp[1]
    # The thesis model never takes up what only the iGPS sees; the bias model does, faster with larger q_bias.
    assert all(math.isinf(p["offset_response_s"]) for p in props)
    slow = filter_properties(point_config(cfg, {"model": "bias", "q_bias": 1e-9}))["offset_response_s"]
    fast = filter_properties(point_config(cfg, {"model": "bias", "q_bias": 1e-7}))["offset_response_s"]
    assert 0 < fast < slow < 5


def test_grid_sweep_writes_results_and_resumes(tmp_path):
    cfg = load_config(write_yaml(tmp_path / "t.yaml", TUNE))
    grid = make_grid(cfg, {"q_bias": "1e-9:1e-7:3"}, "bias,thesis", None)
    assert len(grid.points()) == 4  # q_bias is not swept for the thesis model (no duplicates)
    res = tune_grid(cfg, grid, out_dir=tmp_path / "out", jobs=2)
    assert res.computed == 4  # the scenario's own setting (bias, q_bias 1e-9) is a grid point: not run twice
    rms = [p.path_rms_mm for p in res.points]
    assert rms == sorted(rms)
    assert res.points[0].params["model"] == "bias"
    assert res.points[-1].params["model"] == "thesis"
    assert res.points[0].path_rms_mm <= res.baseline.path_rms_mm
    for name in ("tune.json", "tune.csv", "tune.png"):
        assert (res.out_dir / name).stat().st_size > 100
    data = json.loads((res.out_dir / "tune.json").read_text())
    assert data["best"]["params"] == res.points[0].params
    again = tune_grid(cfg, grid, out_dir=tmp_path / "out", jobs=2)
    assert again.computed == 0  # finished points are kept, not recomputed
    assert [p.path_rms_mm for p in again.points] == rms


def test_tune_csv_holds_every_number_of_the_table(tmp_path):
    """Before: tune.csv had no offset_response_s, which the table and tune.json's points show."""
    import csv

    from igps_cli.experiments.tuning import Grid, TunePoint, TuneResult, write_tune

    point = TunePoint("k", {"model": "bias", "q_bias": 1e-8}, 0.25, 3.0, 2.9e-4, 0.0, 0.456, 1)
    result = TuneResult((point,), tmp_path, computed=1, baseline=point, total=1)
    write_tune(result, Grid({"q_bias": [1e-8]}, ["bias"], (1,)))
    (row,) = csv.DictReader((tmp_path / "tune.csv").open())
    assert float(row["offset_response_s"]) == 0.456
    assert float(row["path_rms_mm"]) == 0.25 and float(row["q_bias"]) == 1e-8


def test_tune_png_keys_the_response_panels_two_curves(tmp_path, monkeypatch):
    """Before: the response panel drew the response and the offset response per setting, with no legend."""
    from matplotlib.figure import Figure

    from igps_cli.experiments.tuning import Grid, TunePoint, TuneResult, plot_tune

    saved: list[Figure] = []
    real = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda fig, *a, **k: (saved.append(fig), real(fig, *a, **k)))
    points = tuple(
        TunePoint(f"k{q}", {"model": "bias", "q": q}, 0.25, 3.0, 2.9e-4, 0.0, 0.456, 1) for q in (1e-6, 1e-5)
    )
    plot_tune(
        TuneResult(points, tmp_path, 2, None, 2),
        Grid({"q": [1e-6, 1e-5]}, ["bias"], (1,)),
        tmp_path / "t.png",
    )
    (fig,) = saved
    response = fig.axes[2]
    labels = [t.get_text() for t in response.get_legend().get_texts()]
    assert labels == ["bias", "bias (offset)"]


def test_grid_sweep_on_two_workers_gives_the_serial_sweep_row_for_row(tmp_path):
    """With workers the filter's properties are worked out beside the runs: the same rows as one by one."""
    cfg = load_config(write_yaml(tmp_path / "t.yaml", TUNE))
    grid = make_grid(cfg, {"q_bias": "1e-9:1e-7:2"}, "bias", None)
    one = tune_grid(cfg, grid, out_dir=tmp_path / "one", jobs=1)
    two = tune_grid(cfg, grid, out_dir=tmp_path / "two", jobs=2)
    fields = ("params", "path_rms_mm", "output_std_rad", "response_time_s", "offset_response_s")
    rows = [[getattr(p, f) for f in fields] for p in one.points]
    assert rows == [[getattr(p, f) for f in fields] for p in two.points]
    assert all(math.isfinite(p.output_std_rad) for p in two.points)


def test_bad_tune_input_exits_2_before_any_run(tmp_path):
    path = write_yaml(tmp_path / "t.yaml", TUNE)
    out = tmp_path / "out"
    for args, msg in (
        (["--q", "1e-3:1e-1:0"], "n >= 1"),
        (["--r-igps", "-1e-6"], "positive"),
        (["--model", "kalman"], "unknown Kalman-filter model"),
        (["--q", "1e-6", "--strategy", "none"], "runs no Kalman filter"),
        (["--q", "1e-6", "--strategy", "pre_plan"], "runs no Kalman filter"),
        ([], "nothing to sweep"),
    ):
        r = runner.invoke(app, ["tune-kf", str(path), "--out", str(out), *args])
        assert r.exit_code == 2, (args, r.output)
        assert msg in r.output
    assert not out.exists()


def test_search_keeps_its_study_and_continues(tmp_path):
    cfg = load_config(write_yaml(tmp_path / "t.yaml", TUNE))
    grid = make_grid(cfg, {"q_bias": "1e-9:1e-7:3"}, None, None)
    first = tune_search(cfg, grid, 3, out_dir=tmp_path / "out", jobs=1)
    assert first.finished == 3 and (first.out_dir / "optuna.db").is_file() and first.failed == ()
    assert 1e-9 <= first.best.params["q_bias"] <= 1e-7 and first.best.path_rms_mm > 0
    assert tune_search(cfg, grid, 2, out_dir=tmp_path / "out", jobs=1).finished == 5


def test_search_json_names_its_folder_absolute(tmp_path, monkeypatch):
    """Before: ``folder`` was the --out given (``out/tune-short``), unlike compare --json's absolute one."""
    pytest.importorskip("optuna")
    write_yaml(tmp_path / "t.yaml", TUNE)
    monkeypatch.chdir(tmp_path)
    args = ["tune-kf", "t.yaml", "--q-bias", "1e-9:1e-7:3", "--search", "1", "--jobs", "1", "--out", "out"]
    r = runner.invoke(app, [*args, "--json", "--quiet"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    assert data["folder"] == str(tmp_path / "out" / "tune-short") and data["trials"] == 1


def test_measure_r_matches_the_sensor_models(tmp_path):
    cfg = load_config(write_yaml(tmp_path / "t.yaml", TUNE))
    r = measure_r(cfg, duration_s=4.0)
    enc = np.array(r["encoder_var_rad2"])
    # The encoders' noise is 2e-5 rad (variance 4e-10); what they see at rest adds the drives' own jitter.
    noise = cfg.sensors.encoder.noise_rad**2
    assert np.all(enc > 0.7 * noise) and np.all(enc < 3 * noise)
    ik = np.array(r["igps_ik_var_rad2"])
    assert r["igps_readings"][0] >= 150
    assert np.all(ik > 10 * enc)  # the IK of a 0.2 mm sensor is far noisier than the encoders
    assert np.all(ik < 1e-4)


def test_the_tune_table_says_what_a_response_of_0_means(tmp_path):
    """Every point showed "response (s) 0.000" without a word: right (the encoders see the step at once and
    r_encoder << q), but it read as a column never filled in."""
    from igps_cli.config import validate_dict
    from igps_cli.estimation.properties import filter_properties
    from igps_cli.experiments.tuning import Grid, TunePoint, TuneResult
    from igps_cli.render import tune_table

    defaults = validate_dict({}, "x.yaml")
    assert filter_properties(defaults)["response_time_s"] == 0.0  # the number is the filter's own
    trusting_less = validate_dict({"kf": {"r_encoder": 1e-3}}, "x.yaml")
    assert filter_properties(trusting_less)["response_time_s"] > 0.0  # and the column can say more
    point = TunePoint("k", {"model": "bias", "q": 1e-6}, 0.25, 3.0, 2.9e-4, 0.0, 0.456, 1)
    grid = Grid({"q": [1e-6]}, ["bias"], (1,))
    caption = " ".join(
        tune_table(
            "t", "joint_traj", TuneResult((point,), tmp_path, 1, point, 1), grid, 125.0
        ).caption.split()
    )
    assert (
        "within 5 % of it" in caption and "offset response: the same for a step only the iGPS sees" in caption
    )
    assert "A response of 0.000 is within the filter step the step arrives in (1/125 Hz = 8 ms)" in caption
    slower = TunePoint("k", {"model": "bias", "q": 1e-8}, 0.25, 3.0, 2.9e-4, 0.072, 0.456, 1)
    caption = tune_table("t", "joint_traj", TuneResult((slower,), tmp_path, 1, None, 1), grid, 125.0).caption
    assert "0.000" not in caption  # said only when a row shows it


def test_a_search_is_the_same_whatever_the_number_of_workers(tmp_path):
    """TPE suggests from the trials told so far: trials asked one per worker would give a 2-core and an 8-core
    machine different searches. The runs' values here are a fixed function of the point (one real run's
    summary, its path RMS replaced), so that 12 trials, past TPE's 10 random start-up ones, stay cheap."""
    from dataclasses import replace

    from igps_cli.experiments.executors import JobResult
    from igps_cli.runner import run_scenario

    cfg = load_config(write_yaml(tmp_path / "t.yaml", TUNE))
    real = run_scenario(cfg, out_dir=tmp_path / "real").summary

    def execute(jobs, workers):
        for j in jobs:
            q_bias = j.scenario["kf"]["q_bias"]
            rms = 1.0 + (math.log10(q_bias) + 8.0) ** 2  # least at q_bias = 1e-8
            yield JobResult(
                j.key, replace(real, metrics=replace(real.metrics, path_rms_mm=rms)), None, None, 0.0
            )

    grid = make_grid(cfg, {"q_bias": "1e-10:1e-6:3"}, None, None)
    found = [
        tune_search(cfg, grid, 12, out_dir=tmp_path / f"jobs{jobs}", jobs=jobs, execute=execute).best.params
        for jobs in (1, 2, 3)
    ]
    assert found[0] == found[1] == found[2]
