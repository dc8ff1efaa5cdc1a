"""Sensor presets next to the iGPS (laser tracker, optical CMM, motion capture) and the sensor trade-off."""

from __future__ import annotations

import json

import pytest
from conftest import SHORT, invoke, write_yaml

from igps_cli.config import IGPS_PRESETS, SENSOR_PRESETS, ConfigError, validate_dict
from igps_cli.experiments.comparison import parse_sensors


@pytest.mark.parametrize("preset", SENSOR_PRESETS)
def test_every_preset_fills_the_whole_measurement_chain(preset):
    cfg = validate_dict({"sensors": {"igps": {"preset": preset}}}, "t.yaml")
    igps = cfg.sensors.igps
    for key, value in IGPS_PRESETS[preset].items():
        assert getattr(igps, key) == value, key
    # every preset states the same chain: rate, noise, latency, stamp, lag, and how its frame was set up
    assert set(IGPS_PRESETS[preset]) == set(IGPS_PRESETS["igps"])


def test_the_presets_rank_as_their_data_sheets_do():
    noise = {p: IGPS_PRESETS[p]["position_noise_mm"] for p in SENSOR_PRESETS}
    assert noise["laser_tracker"] < noise["mocap"] < noise["optical_cmm"] < noise["igps"] < noise["kinect"]
    assert IGPS_PRESETS["laser_tracker"]["rate_hz"] == 1000.0  # AT960: up to 1 kHz
    # the laser tracker's MPE 15 um + 6 um/m at the default 2.3 m sensor distance, halved (typical)
    assert IGPS_PRESETS["laser_tracker"]["position_noise_mm"] == pytest.approx((15 + 6 * 2.3) / 2 * 1e-3)


def test_sensors_option_names_presets():
    assert parse_sensors("all") == list(SENSOR_PRESETS)
    assert parse_sensors("igps, laser_tracker") == ["igps", "laser_tracker"]
    with pytest.raises(ConfigError, match="unknown sensor preset 'theodolite'"):
        parse_sensors("igps,theodolite")


def test_compare_sensors_runs_every_strategy_under_every_sensor(tmp_path):
    path = write_yaml(tmp_path / "short.yaml", SHORT)
    r = invoke(
        "compare", str(path), "--sensors", "igps,laser_tracker", "--strategies", "none,joint_loop",
        "--jobs", "2", "--json", "--out", str(tmp_path / "out"),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    rows = {(row["sensor"], row["strategy"]): row for row in data["rows"]}
    assert set(rows) == {(s, t) for s in ("igps", "laser_tracker") for t in ("none", "joint_loop")}
    assert all(not row["errors"] for row in rows.values())
    # the uncorrected arm does not depend on the sensor; what the sensor sees of it does
    assert rows["igps", "none"]["path_rms_mm"] == rows["laser_tracker", "none"]["path_rms_mm"]
    assert rows["igps", "none"]["sensor_path_rms_mm"] != rows["laser_tracker", "none"]["sensor_path_rms_mm"]
    # each run ran with its sensor: 1 kHz readings from the tracker, 40 Hz from the iGPS
    runs = data["runs"]
    tracker = runs["laser_tracker/joint_loop/s3"]["summary"]["sensors"]["igps_readings"]
    igps = runs["igps/joint_loop/s3"]["summary"]["sensors"]["igps_readings"]
    assert tracker > 20 * igps
    (folder,) = (tmp_path / "out").glob("sensors-short-*")
    assert (folder / "sensors.png").stat().st_size > 10_000
