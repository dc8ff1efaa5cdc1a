"""kf-test: the thesis's filter tests (section 5.2, Tables 5.2-5.5) on the real estimator, logged, read back.

Covers:
  * the three shipped configs: fused RMS below every sensor's; delays cost a little live (~17 %) and nothing
    once every reading has arrived (bit-identical to the undelayed run); the filter's RMS prediction holds;
  * the run folder: summary.json, resolved YAML that re-validates, kf.png, and the MCAP log read back (topics,
    stamps vs log times, counts per sensor rate, values equal to the returned arrays, metadata);
  * determinism across fresh processes;
  * bad input: every case a ConfigError naming the file and the field.
  * sizes: a delay of the whole test, a history longer than it and memory-sized steps, readings and
    history are refused at validation (exit 2, one line, no run folder); a run scenario gets one line;
    summary.json says "running" until the run ends.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, ROOT, invoke, write_yaml

from igps_cli.errors import ConfigError
from igps_cli.experiments.kftest import KfTestConfig, load_kf_test, run_kf_test, validate_kf_test
from igps_cli.io.readers import read_joint_states, read_metadata, topic_counts

NAMES = ("kf_single", "kf_multirate", "kf_delayed")
STEP_NS = 10_000_000  # 1 / f_o at 100 Hz


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("kf")
    return {name: run_kf_test(load_kf_test(CONFIGS / f"{name}.yaml"), out_dir=out) for name in NAMES}


# --------------------------------------------------------------------------------------------------------
# the thesis's numbers


def test_single_sensor_filter_beats_the_sensor(runs):
    r = runs["kf_single"]
    (sensor,) = r.sensors
    assert r.rms < sensor.rms, (r.rms, sensor.rms)  # ~0.079 vs ~0.10
    # Q = R: steady-state P solves P^2 + P q - q^2 = 0 -> P = 0.618 q, RMS sqrt(0.618e-2) = 0.0786
    assert r.rms == pytest.approx(0.0786, rel=0.08)
    np.testing.assert_array_equal(r.estimate, r.estimate_final)  # no delays: live is final


def test_multirate_fusion_beats_every_sensor(runs):
    r = runs["kf_multirate"]
    assert all(r.rms < s.rms for s in r.sensors), (r.rms, r.rms_by_sensor())
    assert r.rms < 0.9 * runs["kf_single"].rms  # the slower sensors do help: ~0.068 vs ~0.079
    assert [s.rate_hz for s in r.sensors] == [100.0, 50.0, 25.0]
    np.testing.assert_array_equal(r.estimate, r.estimate_final)


def test_delayed_fusion_beats_every_sensor_and_stays_close_to_undelayed(runs):
    delayed, undelayed = runs["kf_delayed"], runs["kf_multirate"]
    assert all(delayed.rms < s.rms for s in delayed.sensors)
    assert undelayed.rms <= delayed.rms <= 1.25 * undelayed.rms, (undelayed.rms, delayed.rms)
    # Same seed, same readings: once every reading has arrived the re-filtered past is the undelayed filter,
    # to the last bit (the estimator's exactness property), and the truth and readings are the same.
    np.testing.assert_array_equal(delayed.truth, undelayed.truth)
    for a, b in zip(delayed.sensors, undelayed.sensors, strict=True):
        np.testing.assert_array_equal(a.z, b.z)
    np.testing.assert_array_equal(delayed.estimate_final, undelayed.estimate)
    assert delayed.rms_final == undelayed.rms
    # a delayed sensor alone (latest arrived reading held) is much worse than its readings' own noise
    assert delayed.sensors[2].rms_hold > 2 * delayed.sensors[2].rms


@pytest.mark.parametrize("name", NAMES)
def test_filter_is_well_tuned_rms_matches_prediction(runs, name):
    r = runs[name]
    assert r.rms == pytest.approx(r.rms_predicted, rel=0.1)
    assert all(s.rms == pytest.approx(0.1, rel=0.1) for s in r.sensors)  # R = 1e-2


# --------------------------------------------------------------------------------------------------------
# run folder and log


def test_run_folder_and_summary(runs):
    r = runs["kf_delayed"]
    d = r.run_dir
    assert d.name.startswith("kf_delayed-kf-test-")
    assert {p.name for p in d.iterdir()} == {"log.mcap", "summary.json", "scenario.yaml", "kf.png"}
    summary = json.loads((d / "summary.json").read_text())
    assert summary == json.loads(json.dumps(r.summary))
    assert summary["status"] == "complete" and summary["seed"] == 2017 and summary["steps"] == 3000
    assert summary["rms"]["fused"] == r.rms and summary["rms"]["fused_final"] == r.rms_final
    assert summary["rms"]["sensor_1"] == r.sensors[1].rms
    assert summary["versions"]["mcap"] == "1.6.0" and summary["wall_time_s"] > 0
    assert [s["delay_steps"] for s in summary["sensors"]] == [0, 5, 10]
    assert (
        summary["sensors"][1]["counts"]["in_flight_at_end"] == 2
    )  # taken at 2996 and 2998, due after the end
    again = validate_kf_test(yaml.safe_load((d / "scenario.yaml").read_text()), "scenario.yaml")
    assert again == r.config


def test_log_read_back_matches_result(runs):
    r = runs["kf_delayed"]
    log = r.run_dir / "log.mcap"
    n = r.config.steps
    counts = topic_counts(log)
    assert set(counts) == {"/kf/true", "/kf/estimate", "/kf/sensor_0", "/kf/sensor_1", "/kf/sensor_2"}
    assert counts["/kf/true"] == counts["/kf/estimate"] == n  # one per step
    for i, (divisor, delay) in enumerate([(1, 0), (2, 5), (4, 10)]):
        topic = f"/kf/sensor_{i}"
        arrived = len(range(0, n - delay, divisor))  # taken at 0, d, 2d, ... and arrived before the end
        assert counts[topic] == arrived, topic
        series = read_joint_states(log, topic)
        assert series.names == ("x0",)
        np.testing.assert_array_equal(series.log_ns - series.stamp_ns, delay * STEP_NS)
        np.testing.assert_array_equal(series.stamp_ns, np.arange(arrived) * divisor * STEP_NS)
        np.testing.assert_array_equal(series.position, r.sensors[i].z[:arrived])
    s1 = read_joint_states(log, "/kf/sensor_1")  # thesis sensor 2: delay 5 / f_o
    assert len(s1) > 0 and np.all(s1.log_ns - s1.stamp_ns == 5 * STEP_NS)
    for topic, values in (("/kf/estimate", r.estimate), ("/kf/true", r.truth)):
        series = read_joint_states(log, topic)
        np.testing.assert_array_equal(series.stamp_ns, np.arange(n) * STEP_NS)
        np.testing.assert_array_equal(series.log_ns, series.stamp_ns)
        np.testing.assert_array_equal(series.position, values)
    meta = read_metadata(log)
    assert meta["igps"]["seed"] == "2017"
    assert validate_kf_test(yaml.safe_load(meta["scenario"]["yaml"]), "meta") == r.config


def test_plot_is_a_real_png(runs):
    from matplotlib.image import imread

    for r in runs.values():
        png = r.run_dir / "kf.png"
        data = png.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
        img = imread(png)
        assert img.shape[0] > 300 and img.shape[1] > 600
        assert len(np.unique(img.reshape(-1, img.shape[2]), axis=0)) > 50  # markers, lines, text


# --------------------------------------------------------------------------------------------------------
# determinism


def test_same_numbers_in_fresh_processes(runs, core_load):
    code = textwrap.dedent(
        """
        import json
        from igps_cli.experiments.kftest import load_kf_test, run_kf_test
        r = run_kf_test(load_kf_test("configs/kf_delayed.yaml"), write=False)
        print(json.dumps({"fused": r.rms, "final": r.rms_final, **r.rms_by_sensor()}))
        """
    )

    def fresh() -> str:
        return subprocess.run(
            [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True, timeout=120
        ).stdout

    outs = [fresh()]
    with core_load:  # the second with every core kept busy: the filter's numbers must not follow the load
        outs.append(fresh())
    assert outs[0] == outs[1]
    r = runs["kf_delayed"]
    assert json.loads(outs[0]) == {"fused": r.rms, "final": r.rms_final, **r.rms_by_sensor()}


def test_rate_divisor_and_delay_s_are_the_same_schedule():
    base = yaml.safe_load((CONFIGS / "kf_delayed.yaml").read_text())
    base["duration_s"] = 3
    alt = {**base, "sensors": [dict(s) for s in base["sensors"]]}
    alt["sensors"][1] = {"rate_divisor": 2, "r": [[1.0e-2]], "delay_s": 0.05}
    a = run_kf_test(validate_kf_test(base, "a"), write=False)
    b = run_kf_test(validate_kf_test(alt, "b"), write=False)
    np.testing.assert_array_equal(a.estimate, b.estimate)
    assert a.run_dir is None and b.summary["status"] == "complete"


def test_sine_truth_in_two_dimensions_and_short_history():
    cfg = validate_kf_test(
        {
            "name": "sine",
            "duration_s": 5,
            "dim": 2,
            "true_signal": {"kind": "sine", "amplitude": 0.5, "frequency_hz": 0.2},
            "q": [1.0e-3, 1.0e-3],
            "sensors": [
                {"rate_hz": 100, "r": [[1.0e-2, 2.0e-3], [2.0e-3, 1.0e-2]]},
                {"rate_hz": 20, "r": 1.0e-2, "delay_steps": 8},
            ],
            "history_s": 0.05,  # 5 steps: the second sensor's readings come too late
        },
        "sine",
    )
    r = run_kf_test(cfg, write=False)
    assert r.estimate.shape == (500, 2) and np.isfinite(r.estimate).all()
    assert r.rms < r.sensors[0].rms
    assert len(r.warnings) == 1 and "sensor_1" in r.warnings[0]
    assert r.sensors[1].counts["rejected_old"] == r.sensors[1].counts["arrived"] > 0


# --------------------------------------------------------------------------------------------------------
# bad input

GOOD = {"name": "bad", "duration_s": 1, "sensors": [{"rate_hz": 100, "r": 1.0e-2}]}


def _with(**changes):
    return {**GOOD, **changes}


def _sensor(**changes):
    return {"rate_hz": 100, "r": 1.0e-2, **changes}


BAD = [
    (_with(sensors=[_sensor(rate_hz=0)]), r"sensors\[0\]\.rate_hz: 0 is out of range: must be > 0"),
    (_with(sensors=[_sensor(rate_hz=-5)]), r"sensors\[0\]\.rate_hz"),
    (_with(sensors=[{"rate_divisor": 0, "r": 0.01}]), r"sensors\[0\]\.rate_divisor"),
    (_with(sensors=[_sensor(rate_hz=30)]), r"sensors\[0\]\.rate_hz: 30 Hz does not divide"),
    (_with(sensors=[_sensor(rate_hz=200)]), r"sensors\[0\]\.rate_hz: 200 Hz is faster"),
    (_with(sensors=[_sensor(rate_divisor=2)]), r"sensors\[0\]: give exactly one of rate_hz and rate_divisor"),
    (
        _with(sensors=[_sensor(), _sensor(delay_steps=-1)]),
        r"sensors\[1\]\.delay_steps: .*must be >= 0",
    ),
    (_with(sensors=[_sensor(delay_s=-0.01)]), r"sensors\[0\]\.delay_s"),
    (_with(sensors=[_sensor(delay_s=0.055)]), r"sensors\[0\]\.delay_s: 0.055 s is not a whole number"),
    (_with(sensors=[_sensor(delay_s=0.05, delay_steps=5)]), r"sensors\[0\]: give at most one"),
    (_with(sensors=[_sensor(r=-1.0e-2)]), r"sensors\[0\]\.r: a variance must be >= 0"),
    (_with(q=[-1.0]), r"q: variances must be >= 0"),
    (_with(dim=2, sensors=[_sensor(r=[[1, 0.5], [0.1, 1]])]), r"sensors\[0\]\.r: .*not symmetric"),
    (_with(dim=2, q=[[1, 2], [2, 1]]), r"q: the matrix is not symmetric positive semi-definite .*eigenvalue"),
    (_with(dim=2, p0=[[1, 0], [0]]), r"p0: a covariance matrix must be square"),
    (
        _with(dim=2, sensors=[_sensor(r=[[1, 0, 0], [0, 1, 0], [0, 0, 1]])]),
        r"sensors\[0\]\.r: a 3x3 .*dim = 2",
    ),
    (_with(dim=3, p0=[1.0, 1.0]), r"p0: 2 variances given, but dim = 3"),
    (_with(true_signal={"kind": "random_walk", "q": [[1.0, 0.0], [0.0, 1.0]]}), r"true_signal\.q: a 2x2"),
    (_with(q="big"), r"q: expected a number"),
    (_with(true_signal={"kind": "square"}), r"true_signal: .*'square'"),
    (_with(sensors=[]), r"sensors: List should have at least 1 item"),
    (_with(sensors=[_sensor(noise=1)]), r"sensors\[0\]\.noise: unknown key"),
    (_with(sensors=[_sensor(name="s"), _sensor(name="s")]), r"sensors\[1\]\.name: 's' is used"),
    (_with(duration_s=0.005), r"duration_s: 0.005 s is not a whole number of steps"),
    (_with(output_rate_hz=0), r"output_rate_hz"),
    (_with(name="../escape"), r"name: name may hold"),
    # sizes: a delay of the whole test delivers nothing; memory is bounded before anything is allocated
    (
        _with(sensors=[_sensor(delay_steps=100)]),
        r"sensors\[0\]\.delay_steps: 100 is not shorter than the test \(100 steps\): no reading would arrive",
    ),
    (
        _with(sensors=[_sensor(), _sensor(delay_s=1.5)]),
        r"sensors\[1\]\.delay_s: 1.5 s \(150 steps\) is not shorter",
    ),
    (_with(history_s=1.5), r"history_s: 1.5 s is longer than the test \(100 steps = 1 s\)"),
    (_with(history_s=1e307), r"history_s: 1e\+307 s is longer than the test"),
    (_with(duration_s=2001, dim=100), r"duration_s: 200100 steps of a 100-dimensional state .* 20000000"),
    (_with(duration_s=20000, sensors=[_sensor(), _sensor(), _sensor()]), r"sensors: 6000000 readings in all"),
    (
        _with(duration_s=30, dim=100, sensors=[_sensor(), _sensor(delay_steps=2500)]),
        r"sensors\[1\]\.delay_steps: a history of 2501 steps of a 100-dimensional filter",
    ),
]


@pytest.mark.parametrize(("data", "match"), BAD, ids=[m.split(":")[0].replace("\\", "") for _, m in BAD])
def test_bad_input_names_file_and_field(tmp_path: Path, data, match):
    path = write_yaml(tmp_path / "bad.yaml", data)
    with pytest.raises(ConfigError, match=rf"bad\.yaml: {match}"):
        load_kf_test(path)


def test_unreadable_files(tmp_path: Path):
    with pytest.raises(ConfigError, match="no such file"):
        load_kf_test(tmp_path / "missing.yaml")
    (tmp_path / "broken.yaml").write_text("sensors: [\n")
    with pytest.raises(ConfigError, match=r"broken\.yaml: malformed YAML"):
        load_kf_test(tmp_path / "broken.yaml")


def test_overrides_are_validated_too():
    cfg = load_kf_test(CONFIGS / "kf_single.yaml", {"seed": 5, "duration_s": 2})
    assert cfg.seed == 5 and cfg.steps == 200
    given = r"kf_single\.yaml \(the value set on the command line\): sensors\[0\]\.rate_hz"
    with pytest.raises(ConfigError, match=given):
        load_kf_test(CONFIGS / "kf_single.yaml", {"sensors": [{"rate_hz": 0, "r": 0.01}]})


def test_a_wrong_value_set_on_the_command_line_is_named_as_the_command_line_s(tmp_path: Path):
    """As for a scenario (README, Reliability): a --set or --seed value is not the file's mistake."""
    single = CONFIGS / "kf_single.yaml"
    for args, field in (
        (["kf-test", str(single), "--seed", "-1", "--out", str(tmp_path / "o")], "seed: -1 is out of range"),
        (["validate", str(single), "--set", "q=-1"], "q: a variance"),
    ):
        r = invoke(*args)
        assert r.returncode == 2, r.stderr
        assert r.stderr.startswith(f"error: {single} (the value set on the command line): {field}"), r.stderr
    assert not (tmp_path / "o").exists()
    bad = write_yaml(tmp_path / "bad.yaml", {**yaml.safe_load(single.read_text()), "q": -1})
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(bad))}: q: a variance"):
        load_kf_test(bad, {"seed": 4})  # the file's own mistake stays the file's


def test_estimator_errors_become_config_errors():
    # model_construct skips validation: the estimator's own ValueError is still reported as a ConfigError
    good = validate_kf_test(GOOD, "good")
    unchecked = KfTestConfig.model_construct(**{**dict(good), "q": [[1.0, 2.0], [0.0, 1.0]], "dim": 2})
    with pytest.raises(ConfigError, match="bad: filter model: Q is not symmetric"):
        run_kf_test(unchecked, write=False)
    # nothing uncertain anywhere: the innovation covariance is singular
    degenerate = validate_kf_test(_with(q=0.0, p0=0.0, sensors=[_sensor(r=0.0)]), "degenerate")
    with pytest.raises(ConfigError, match="singular"):
        run_kf_test(degenerate, write=False)


def test_delay_just_shorter_than_the_test_still_runs():
    # the boundary of the delay bound: the reading taken at step 0 arrives at the last step
    cfg = validate_kf_test(_with(sensors=[_sensor(delay_steps=99)]), "last")
    assert cfg.steps == 100 and cfg.history_steps() == 100
    (sensor,) = run_kf_test(cfg, write=False).sensors
    assert sensor.counts["arrived"] == 1 and sensor.counts["in_flight_at_end"] == 99


@pytest.mark.parametrize("delay", ["1000000000", "100000000000000", "3000"])
def test_cli_refuses_a_delay_of_the_whole_test_at_once(tmp_path: Path, delay: str):
    # delay_steps 1e9 used to allocate ~24 GB (OOM-killed) and 1e14 to end in a MemoryError: now refused at
    # validation, before the run folder or the estimator exist
    sensors = f"sensors=[{{rate_hz: 100, r: 0.01, delay_steps: {delay}}}]"
    args = [str(CONFIGS / "kf_single.yaml"), "--set", sensors]
    for command in (["kf-test", *args, "--out", str(tmp_path)], ["validate", *args]):
        r = invoke(*command)
        assert r.returncode == 2 and "Traceback" not in r.stderr, (r.returncode, r.stderr)
        assert r.stderr.strip().splitlines() == [
            f"error: {CONFIGS / 'kf_single.yaml'}: sensors[0].delay_steps: {delay} is not shorter than the "
            "test (3000 steps): no reading would arrive"
        ]
    assert not list(tmp_path.iterdir())  # no run folder


def test_a_run_scenario_given_to_kf_test_gets_one_line(tmp_path: Path):
    path = CONFIGS / "joint_traj.yaml"
    with pytest.raises(ConfigError, match=r"joint_traj\.yaml: a run scenario, not a kf-test file"):
        load_kf_test(path)
    r = invoke("kf-test", str(path), "--out", str(tmp_path))
    assert r.returncode == 2 and "Traceback" not in r.stderr, (r.returncode, r.stderr)
    assert r.stderr.strip().splitlines() == [
        f"error: {path}: a run scenario, not a kf-test file: run it with igps run (or igps compare)"
    ]
    # a kf-test file with a stray scenario key is still a kf-test file, and its key is named as unknown
    stray = write_yaml(tmp_path / "stray.yaml", {**GOOD, "strategy": "joint_traj"})
    with pytest.raises(ConfigError, match=r"stray\.yaml: strategy: unknown key"):
        load_kf_test(stray)


def test_summary_says_running_until_the_run_ends(tmp_path: Path, monkeypatch):
    from igps_cli.experiments.kftest import run

    seen = []

    def interrupted(cfg, model, run_dir):
        seen.append(json.loads((run_dir / "summary.json").read_text())["status"])
        raise KeyboardInterrupt

    monkeypatch.setattr(run, "_simulate", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_kf_test(validate_kf_test(GOOD, "good"), out_dir=tmp_path)
    (summary,) = tmp_path.glob("*/summary.json")
    assert seen == ["running"] and json.loads(summary.read_text())["status"] == "interrupted"


def test_the_printed_prediction_is_the_live_filters_not_the_after_arrival_ones(tmp_path: Path):
    """Before: 'after all readings arrived: RMS 0.0675; the filter predicts 0.0786' on kf_delayed.yaml,
    which read as a prediction of the after-arrival 0.0675; it is sqrt(mean diag P) of the live filter."""
    r = invoke("kf-test", str(CONFIGS / "kf_delayed.yaml"), "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    (line,) = [line for line in r.stdout.splitlines() if "predicts" in line]
    (run_dir,) = tmp_path.iterdir()
    rms = json.loads((run_dir / "summary.json").read_text())["rms"]
    assert line == (
        f"the live filter's own covariance predicts RMS {rms['fused_predicted']:.4f}; "
        f"after all readings arrived: RMS {rms['fused_final']:.4f}"
    )


def test_a_misspelt_kf_test_key_gets_a_did_you_mean():
    """kf-test files are checked by their own model: its keys are the ones suggested, a sensor's too."""
    single = CONFIGS / "kf_single.yaml"
    with pytest.raises(ConfigError, match=r"duraton_s: unknown key; did you mean 'duration_s'\?"):
        load_kf_test(single, {"duraton_s": 2})
    with pytest.raises(ConfigError, match=r"sensors\[0\]\.rate_hx: unknown key; did you mean 'rate_hz'\?"):
        load_kf_test(single, {"sensors": [{"rate_hx": 100, "r": 0.01}]})


def test_kf_png_says_which_window_it_shows_and_names_its_axis():
    """kf.png showed the first 2 s of a 30 s test without saying so, its axis labelled "x0"."""
    from dataclasses import fields

    from igps_cli.experiments.kftest import kf_figure

    r = run_kf_test(load_kf_test(CONFIGS / "kf_delayed.yaml", {"duration_s": 3}), write=False)
    result = {f.name: getattr(r, f.name) for f in fields(r)}
    ax = kf_figure(result, 2.0).axes[0]
    assert ax.get_ylabel() == "x0, the state (unitless)"
    assert "first 2 s of the 3 s test (plot_s; RMS values over the whole test)" in ax.get_title()
    assert "the whole 3 s test" in kf_figure(result, None).axes[0].get_title()
    assert "the whole 3 s test" in kf_figure(result, 5.0).axes[0].get_title()  # a window beyond the end
    r = run_kf_test(load_kf_test(CONFIGS / "kf_delayed.yaml", {"duration_s": 1, "dim": 2}), write=False)
    result = {f.name: getattr(r, f.name) for f in fields(r)}
    assert kf_figure(result).axes[0].get_ylabel() == "x0, state component 1 of 2 (unitless)"


def test_a_kf_test_records_the_versions_a_scenario_run_records_without_importing_the_runner(tmp_path: Path):
    """kf-test's summary and log name the same libraries as a run's, from igps_cli.versions; the runner (and
    the world, planning and strategies it imports) stays unloaded."""
    code = f"""
import json, sys
from pathlib import Path
from igps_cli.experiments.kftest import load_kf_test, run_kf_test
cfg = load_kf_test({str(CONFIGS / "kf_single.yaml")!r}, {{"duration_s": 1}})
r = run_kf_test(cfg, out_dir=Path({str(tmp_path)!r}))
print(json.dumps({{"runner": "igps_cli.runner" in sys.modules, "run_dir": str(r.run_dir)}}))
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    seen = json.loads(proc.stdout)
    from igps_cli import runner, versions

    assert seen["runner"] is False
    assert runner.PACKAGES == versions.PACKAGES
    run_dir = Path(seen["run_dir"])
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["versions"] == runner.package_versions() == versions.package_versions()
    logged = read_metadata(run_dir / "log.mcap")["igps"]
    assert logged == {"seed": str(summary["seed"]), **runner.package_versions()}
