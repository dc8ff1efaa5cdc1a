"""Sensor models: the integer clock, the iGPS noise level, frames, calibration error, encoders."""

from __future__ import annotations

import math

import numpy as np

from igps_cli.config import EncoderConfig, IgpsConfig
from igps_cli.kinematics import pose_from_list
from igps_cli.sensors import Encoder, PoseTracker, schedule


def test_schedule_is_exact_on_the_physics_clock():
    t = schedule(30.0, 1000.0, 60_000)
    assert set(np.diff(t)) == {33, 34}  # no drift: 30 Hz on a 1 kHz clock
    assert all(t[n] == math.ceil(n * 1000 / 30) for n in range(len(t)))
    assert len(t) == 1800
    np.testing.assert_array_equal(schedule(40.0, 1000.0, 1000), np.arange(0, 1000, 25))


def test_igps_noise_is_the_configured_3d_rms_and_frames_round_trip():
    cfg = IgpsConfig(speed_noise_mm_per_m_s=0.0)
    tracker = PoseTracker(cfg, 1000.0, 10**6, np.random.default_rng(1))
    T = pose_from_list([0.45, 0.1, 0.25, 1, 0, 0, 0])
    errs = []
    for k in tracker.ticks[:4000]:
        r = tracker.read(k, T)
        errs.append(tracker.to_base(r)[:3, 3] - T[:3, 3])
    rms_mm = math.sqrt(np.mean(np.sum(np.square(errs), axis=1))) * 1e3
    assert abs(rms_mm - 0.2) < 0.01  # thesis Table 5.1: 0.2 mm RMS static
    assert np.abs(np.mean(errs, axis=0)).max() < 1e-5  # unbiased: the exact calibration
    # The reading is expressed in the iGPS frame, far from the robot's.
    assert np.linalg.norm(r.T_sensor[:3, 3] - T[:3, 3]) > 1.0


def test_calibration_error_biases_every_reading():
    cfg = IgpsConfig(
        position_noise_mm=0.0,
        orientation_noise_deg=0.0,
        speed_noise_mm_per_m_s=0.0,
        calibration_error_mm=[1.0, 0.0, 0.0],
    )
    tracker = PoseTracker(cfg, 1000.0, 1000, np.random.default_rng(0))
    T = pose_from_list([0.45, 0.1, 0.25, 1, 0, 0, 0])
    bias = tracker.to_base(tracker.read(0, T))[:3, 3] - T[:3, 3]
    assert abs(np.linalg.norm(bias) - 1e-3) < 1e-9


def test_speed_adds_noise():
    still, moving = [], []
    for speed_m_s, out in ((0.0, still), (1.0, moving)):
        tracker = PoseTracker(IgpsConfig(), 1000.0, 10**6, np.random.default_rng(2))
        for i, k in enumerate(tracker.ticks[:2000]):
            T = pose_from_list([0.45, speed_m_s * k / 1000.0, 0.25, 1, 0, 0, 0])
            if i:
                out.append(tracker.to_base(tracker.read(k, T))[:3, 3] - T[:3, 3])
            else:
                tracker.read(k, T)
    rms = [math.sqrt(np.mean(np.sum(np.square(e), axis=1))) * 1e3 for e in (still, moving)]
    assert abs(rms[0] - 0.2) < 0.02 and abs(rms[1] - 3.5) < 0.3  # 0.2 + 3.3 mm at 1 m/s (thesis 2.1.3)


def test_encoder_quantization_and_noise():
    enc = Encoder(EncoderConfig(noise_rad=0.0, quantization_rad=1e-4), 1000.0, np.random.default_rng(0))
    r = enc.read(5, np.full(6, 0.12345), np.zeros(6))
    np.testing.assert_allclose(r.q, 0.1234, atol=1e-12)
    assert r.taken_tick == 5 and r.arrival_tick == 5
