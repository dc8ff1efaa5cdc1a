"""Sensor models: the integer clock, the iGPS noise level, frames, calibration error, encoders."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from igps_cli.config import EncoderConfig, IgpsConfig
from igps_cli.kinematics import pose_from_list
from igps_cli.sensors import Encoder, PoseTracker, schedule


def test_schedule_is_exact_on_the_physics_clock():
    t = schedule(30.0, 1000.0, 60_000)
    assert set(np.diff(t)) == {33, 34}  # no drift: 30 Hz on a 1 kHz clock
    assert all(t[n] == math.ceil(n * 1000 / 30) for n in range(len(t)))
    assert len(t) == 1800
    np.testing.assert_array_equal(schedule(40.0, 1000.0, 1000), np.arange(0, 1000, 25))


@pytest.mark.parametrize(
    "rate_hz, physics_hz", [(7.5, 1234.5), (33.3, 1000.0), (0.37, 2000.0), (999.9, 1000.0)]
)
def test_schedule_is_the_exact_rational_ceiling_at_odd_rates(rate_hz: float, physics_hz: float) -> None:
    """The integer-array schedule against ceil(n * ratio) in exact fractions, up to the last tick."""
    ratio = Fraction(physics_hz).limit_denominator(10**6) / Fraction(rate_hz).limit_denominator(10**6)
    t = schedule(rate_hz, physics_hz, 20_000).tolist()
    exact = [math.ceil(n * ratio) for n in range(len(t) + 1)]
    assert t == exact[:-1]
    assert exact[-1] >= 20_000  # and nothing before the end is missing


#: the sensor alone: no calibration, tool-offset or dynamic error (each has its own test below)
IDEAL = {
    "dynamic_lag_s": 0.0,
    "calibration_sigma_mm": 0.0,
    "calibration_sigma_deg": 0.0,
    "tool_offset_sigma_mm": 0.0,
    "tool_offset_sigma_deg": 0.0,
}
NOISELESS = {**IDEAL, "position_noise_mm": 0.0, "orientation_noise_deg": 0.0}
T_TOOL = pose_from_list([0.45, 0.1, 0.25, 1, 0, 0, 0])  # tool pointing down: tool x = base x, z = -z


def _bias_mm(tracker: PoseTracker, T: np.ndarray = T_TOOL) -> np.ndarray:
    return (tracker.to_base(tracker.read(0, T))[:3, 3] - T[:3, 3]) * 1e3


def test_igps_noise_is_the_configured_3d_rms_and_frames_round_trip():
    tracker = PoseTracker(IgpsConfig(**IDEAL), 1000.0, 10**6, np.random.default_rng(1))
    errs = []
    for k in tracker.ticks[:4000]:
        r = tracker.read(k, T_TOOL)
        errs.append(tracker.to_base(r)[:3, 3] - T_TOOL[:3, 3])
    rms_mm = math.sqrt(np.mean(np.sum(np.square(errs), axis=1))) * 1e3
    assert abs(rms_mm - 0.2) < 0.01  # thesis Table 5.1: 0.2 mm RMS static
    assert np.abs(np.mean(errs, axis=0)).max() < 1e-5  # unbiased: the exact calibration
    # The reading is expressed in the iGPS frame, far from the robot's.
    assert np.linalg.norm(r.T_sensor[:3, 3] - T_TOOL[:3, 3]) > 1.0


def test_calibration_translation_error_biases_every_reading():
    tracker = PoseTracker(IgpsConfig(**NOISELESS, calibration_error_mm=[1.0, 0.0, 0.0]), 1000.0, 1000, RNG0())
    # the controller believes every point 1 mm off, the other way: p_believed = E^-1 p
    np.testing.assert_allclose(_bias_mm(tracker), [-1.0, 0.0, 0.0], atol=1e-9)


def test_calibration_rotation_error_pivots_with_its_lever_arm():
    # 0.05 deg about z. Pivot at the robot base (a frame set up by probing at the robot, as the thesis
    # did): the tool moves by its distance from the base's z axis times the angle. Pivot at the sensor's
    # origin (2.0, -1.0, -0.5) m: by the distance from there, 1.9 m, ten times as much.
    theta = math.radians(0.05)
    at_base = math.hypot(0.45, 0.1) * theta * 1e3  # 0.40 mm
    at_sensor = math.hypot(0.45 - 2.0, 0.1 + 1.0) * theta * 1e3  # 1.66 mm
    for pivot, expected in (("robot_base", at_base), ("sensor_origin", at_sensor)):
        cfg = IgpsConfig(**NOISELESS, calibration_error_deg=[0.0, 0.0, 0.05], calibration_pivot=pivot)
        bias = _bias_mm(PoseTracker(cfg, 1000.0, 1000, RNG0()))
        assert np.linalg.norm(bias) == pytest.approx(expected, rel=1e-6), pivot
        assert abs(bias[2]) < 1e-9  # a rotation about z moves nothing along z
    assert at_sensor > 4 * at_base


def test_calibration_errors_are_drawn_per_seed_from_their_own_stream():
    cfg = IgpsConfig(**{**NOISELESS, "calibration_sigma_mm": 0.2})
    a = _bias_mm(PoseTracker(cfg, 1000.0, 1000, RNG0(), calibration_rng=np.random.default_rng(1)))
    b = _bias_mm(PoseTracker(cfg, 1000.0, 1000, RNG0(), calibration_rng=np.random.default_rng(1)))
    c = _bias_mm(PoseTracker(cfg, 1000.0, 1000, RNG0(), calibration_rng=np.random.default_rng(2)))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3 and 0.01 < np.linalg.norm(a) < 1.5


def test_tool_offset_error_is_in_the_tool_frame():
    cfg = IgpsConfig(**NOISELESS, tool_offset_error_mm=[0.0, 0.0, 1.0])
    tracker = PoseTracker(cfg, 1000.0, 1000, RNG0())
    # pointing down, the tool's z is the base's -z: the reported tool0 sits 1 mm lower
    np.testing.assert_allclose(_bias_mm(tracker), [0.0, 0.0, -1.0], atol=1e-9)
    sideways = pose_from_list([0.45, 0.1, 0.25, 0.0, math.pi / 2, 0.0])  # tool z along base x
    np.testing.assert_allclose(_bias_mm(tracker, sideways), [1.0, 0.0, 0.0], atol=1e-9)


def test_a_moving_probe_lags_systematically():
    # Wang et al. 2011: a MEAN (systematic) error growing with speed, 3-4 mm at 1 m/s: the dynamic lag.
    for speed, expected_mm in ((1.0, 3.3), (0.1, 0.33)):
        cfg = IgpsConfig(**{**IDEAL, "dynamic_lag_s": 0.0033})
        tracker = PoseTracker(cfg, 1000.0, 10**6, np.random.default_rng(2))
        errs = []
        for i, k in enumerate(tracker.ticks[:2000]):
            T = pose_from_list([0.45, speed * k / 1000.0, 0.25, 1, 0, 0, 0])
            r = tracker.read(k, T)
            if i:
                errs.append((tracker.to_base(r)[:3, 3] - T[:3, 3]) * 1e3)
        mean = np.mean(errs, axis=0)
        assert mean[1] == pytest.approx(-expected_mm, abs=0.02)  # behind, along the motion, on average
        assert abs(mean[0]) < 0.02 and abs(mean[2]) < 0.02


def test_speed_noise_is_random_not_a_bias():
    cfg = IgpsConfig(**{**IDEAL, "speed_noise_mm_per_m_s": 3.3})
    tracker = PoseTracker(cfg, 1000.0, 10**6, np.random.default_rng(2))
    errs = []
    for i, k in enumerate(tracker.ticks[:2000]):
        T = pose_from_list([0.45, k / 1000.0, 0.25, 1, 0, 0, 0])  # 1 m/s
        r = tracker.read(k, T)
        if i:
            errs.append((tracker.to_base(r)[:3, 3] - T[:3, 3]) * 1e3)
    rms = math.sqrt(np.mean(np.sum(np.square(errs), axis=1)))
    assert abs(rms - 3.5) < 0.3 and np.abs(np.mean(errs, axis=0)).max() < 0.3


def test_the_stamp_the_filter_is_told():
    T = T_TOOL
    for stamp, sync_s, expected in (("sampled", 0.0, 100), ("arrival", 0.0, 130), ("sampled", 0.004, 104)):
        cfg = IgpsConfig(**IDEAL, latency_s=0.03, stamp=stamp, time_sync_error_s=sync_s)
        tracker = PoseTracker(cfg, 1000.0, 10**4, RNG0())
        r = tracker.read(100, T)
        assert r.taken_tick == 100 and r.arrival_tick == 130
        assert tracker.arrived_pose(r).stamp_tick == expected, stamp


def RNG0() -> np.random.Generator:  # noqa: N802 - reads as a constant at the call sites
    return np.random.default_rng(0)


def test_encoder_quantization_and_noise():
    enc = Encoder(EncoderConfig(noise_rad=0.0, quantization_rad=1e-4), 1000.0, np.random.default_rng(0))
    r = enc.read(5, np.full(6, 0.12345), np.zeros(6))
    np.testing.assert_allclose(r.q, 0.1234, atol=1e-12)
    assert r.taken_tick == 5 and r.arrival_tick == 5


def test_readings_are_delivered_by_arrival_and_the_rest_stay_in_flight():
    # Jitter reorders readings in flight: deliver gives those arrived, ordered by arrival (ties in the
    # order taken), and keeps the others; one reading in flight (the usual case) takes a short path.
    enc = Encoder(EncoderConfig(), 1000.0, np.random.default_rng(0))
    assert enc.deliver(0) == []
    enc.in_flight = [enc.read(0, np.zeros(6), np.zeros(6))]
    assert enc.deliver(-1) == [] and len(enc.in_flight) == 1
    assert [r.taken_tick for r in enc.deliver(0)] == [0] and enc.in_flight == []
    for taken, arrival in ((1, 9), (2, 5), (3, 7), (4, 5), (5, 20)):
        r = enc.read(taken, np.zeros(6), np.zeros(6))
        enc.in_flight.append(type(r)(taken, arrival, r.q, r.dq))
    assert [r.taken_tick for r in enc.deliver(8)] == [2, 4, 3]
    assert [r.taken_tick for r in enc.in_flight] == [1, 5]
    assert [r.taken_tick for r in enc.deliver(30)] == [1, 5] and enc.in_flight == []


def test_the_sensing_bench_runs():
    # make bench's per-call figures of the sensing path (no timing asserted: speed goals are not tests)
    from benchmarks.bench import bench_sensing

    r = bench_sensing(ticks=30, repeats=1)
    assert set(r) == {"stage_tick_us", "ik_solve_us", "igps_read_us", "encoder_read_us"}
    assert all(math.isfinite(v) and v > 0 for v in r.values())
