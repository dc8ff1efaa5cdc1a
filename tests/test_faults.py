"""Sensor and simulation faults: counted, logged, never a crash, a NaN or a jump handed to the joints."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIGS, IDEAL_IGPS, SHORT, write_yaml

from igps_cli.config import load_config
from igps_cli.errors import SimulationError
from igps_cli.io.readers import read_joint_states, read_poses
from igps_cli.runner import run_scenario

BASE = {**SHORT, "strategy": "joint_loop"}


def _run(tmp_path, faults: dict, kf: dict | None = None, write: bool = False):
    data = {
        **BASE,
        "sensors": {"igps": {**IDEAL_IGPS, "faults": faults}},
        "kf": {"model": "bias", **(kf or {})},
    }
    return run_scenario(
        load_config(write_yaml(tmp_path / "f.yaml", data)), out_dir=tmp_path / "runs", write=write
    )


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("clean"), {})


def _commands_are_smooth(run) -> None:
    cmd = read_joint_states(run.run_dir / "log.mcap", "/joint_states/command")
    assert np.isfinite(cmd.position).all() and np.isfinite(cmd.velocity).all()
    assert np.abs(np.diff(cmd.position, axis=0)).max() < 5e-3  # rad per 8 ms: no jump


def test_outliers_are_gated_and_counted(tmp_path, clean):
    gated = _run(tmp_path, {"outlier_rate": 0.1, "outlier_mm": 20.0}, {"gate_igps": 5.0}, write=True)
    s = gated.summary.sensors.to_dict()
    assert s["igps_outliers"] > 5
    # every spike is rejected (and maybe a rare true reading) but one while the filter's prior is still
    # wide at power-up, which the Mahalanobis gate lets through by design
    assert s["kf_igps_gated"] >= s["igps_outliers"] - 1
    assert s["kf_igps_gated"] <= s["igps_outliers"] + 2
    assert gated.metrics.path_rms_mm < 1.3 * clean.metrics.path_rms_mm
    _commands_are_smooth(gated)
    ungated = _run(tmp_path, {"outlier_rate": 0.1, "outlier_mm": 20.0}, write=True)
    assert ungated.metrics.path_rms_mm > gated.metrics.path_rms_mm  # gating is what protects the path
    _commands_are_smooth(ungated)


def test_a_stuck_sensor_is_detected_by_its_repeats(tmp_path, clean):
    r = _run(tmp_path, {"stuck": [{"start_s": 0.9, "end_s": 1.9}]}, write=True)
    s = r.summary.sensors.to_dict()
    assert s["igps_stuck"] == 40 and s["igps_repeats_rejected"] == 40
    assert r.metrics.path_rms_mm < 2 * clean.metrics.path_rms_mm
    _commands_are_smooth(r)


def test_timing_jitter_reorders_readings_and_the_filter_copes(tmp_path, clean):
    r = _run(tmp_path, {"jitter_s": 0.03}, {"history_s": 0.5}, write=True)
    # reordered in flight: logged as they arrived, some were taken before one logged ahead of them
    igps = read_poses(r.run_dir / "log.mcap", "/igps/pose")
    assert np.all(np.diff(igps.log_ns) >= 0) and np.any(np.diff(igps.stamp_ns) < 0)
    s = r.summary.sensors.to_dict()
    assert s["kf_igps_applied"] >= clean.summary.sensors.extra["kf_igps_applied"] - 3
    assert r.metrics.path_rms_mm < 1.5 * clean.metrics.path_rms_mm
    _commands_are_smooth(r)
    # Jitter longer than the filter's history: late readings are rejected and counted, never misapplied.
    late = _run(tmp_path, {"jitter_s": 0.2}, {"history_s": 0.05})
    assert late.summary.sensors.extra["kf_igps_rejected_old"] > 0


def test_ik_failures_are_counted_and_skipped(tmp_path):
    r = _run(tmp_path, {"ik_failure_rate": 0.3}, write=True)
    s = r.summary.sensors.to_dict()
    assert s["igps_ik_failures_injected"] > 10
    assert s["ik_failures"] == s["igps_ik_failures_injected"]
    ik = read_joint_states(r.run_dir / "log.mcap", "/igps/joints")
    assert np.isnan(ik.position).any(axis=1).sum() == s["ik_failures"]  # logged as NaN, never fed to the KF
    _commands_are_smooth(r)


def test_a_spring_too_stiff_for_the_physics_rate_stops_the_run(tmp_path):
    # wrist 3 moves 1e-4 kg m^2: 1e5 N m/rad is a 5 kHz mode, which explicit 1 kHz integration cannot hold.
    data = {
        **SHORT,
        "robot": {
            **SHORT["robot"],
            "errors": {"stiffness_nm_per_rad": [2.0e4, 2.0e4, 1.0e4, 3.0e3, 3.0e3, 1.0e5]},
        },
    }
    with pytest.raises(SimulationError, match=r"diverged at t = \d+\.\d+ s: wrist_3_joint") as e:
        run_scenario(load_config(write_yaml(tmp_path / "stiff.yaml", data)), write=False)
    assert "check the stiffness, gains and physics rate" in str(e.value)  # not the speeds: they are the arm's


def test_a_motion_planned_faster_than_the_arm_names_the_speed_limits_first():
    """Velocity limits above the arm's rated speeds stopped the run with "check the stiffness, gains and
    physics rate": the cause was the trajectory's own speed, which no tuning can follow."""
    fast = {
        "trajectory.obstacles": [],
        "trajectory.velocity_limits_rad_s": [10.0] * 6,
        "trajectory.acceleration_limits_rad_s2": [100.0] * 6,
        "trajectory.speed_scale": 1.0,
    }
    with pytest.raises(SimulationError) as e:
        run_scenario(load_config(CONFIGS / "obstacle.yaml", fast), write=False)
    message = str(e.value)
    said = "; check trajectory.velocity_limits_rad_s x speed_scale (up to 10.00 rad/s: above the arm's rated "
    assert "diverged" in message and said + "joint speeds), the stiffness, gains and physics rate" in message


def test_random_dropouts_and_encoder_latency(tmp_path):
    data = {
        **BASE,
        "sensors": {
            "igps": {**IDEAL_IGPS, "dropout_rate_hz": 1.0, "dropout_duration_s": 0.2},
            "encoder": {"latency_s": 0.008},
        },
    }
    path = write_yaml(tmp_path / "d.yaml", data)
    a = run_scenario(load_config(path), out_dir=tmp_path / "runs")
    b = run_scenario(load_config(path), write=False)
    assert a.summary.sensors.igps_dropped > 0
    assert a.summary.sensors.igps_dropped == b.summary.sensors.igps_dropped  # seeded
    assert a.metrics.path_rms_mm == b.metrics.path_rms_mm
    enc = read_joint_states(a.run_dir / "log.mcap", "/joint_states/encoder")
    assert np.all(enc.log_ns - enc.stamp_ns == 8_000_000)  # stamped when taken, logged when it arrived


def test_a_history_shorter_than_the_delay_is_warned_about(tmp_path):
    data = {
        **BASE,
        "kf": {"model": "bias", "history_s": 0.01},
        "sensors": {"igps": {**IDEAL_IGPS, "latency_s": 0.05}},
    }
    r = run_scenario(load_config(write_yaml(tmp_path / "h.yaml", data)), write=False)
    assert any("exceeds the estimator history" in w for w in r.summary.warnings)
    assert r.summary.sensors.extra["kf_igps_rejected_old"] > 0
