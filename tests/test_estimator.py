"""Tests of igps_cli.estimation.filter and its models: the multi-rate, delayed Kalman filter.

Covers:
  * exactness (hypothesis): delayed, out-of-order, multi-rate readings give the state of an ordinary filterpy
    KalmanFilter that saw every reading at its true step, with and without gating;
  * own predict/update vs filterpy on the same data (1e-12);
  * the thesis's filter tests (Tables 5.2-5.5) as unit checks;
  * bias model vs thesis model on an offset only the iGPS sees; steady-state gains of the thesis defaults;
  * statuses (old, future, gated, downsampled), gating re-decided on replay, dropouts;
  * validation errors and the history helpers.
"""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from benchmarks.estimator import bench_estimator
from igps_cli.estimation.filter import (
    STATUSES,
    Estimator,
    KFModel,
    SensorModel,
    check_history,
    history_steps_for,
    steady_state_gains,
)
from igps_cli.estimation.kernels import lu_solve
from igps_cli.estimation.models.bias import bias_model
from igps_cli.estimation.models.bias_rate import bias_rate_model
from igps_cli.estimation.models.constant_velocity import constant_velocity_model
from igps_cli.estimation.models.thesis import thesis_model

# --------------------------------------------------------------------------------------------------------
# helpers


def assert_close(actual: np.ndarray, expected: np.ndarray) -> None:
    """1e-12 relative, and 1e-12 absolute relative to the largest entry (P entries are ~1e-9 here)."""
    scale = max(float(np.max(np.abs(expected))), 1e-300)
    np.testing.assert_allclose(actual, expected, rtol=1e-12, atol=1e-12 * scale)


def reference_run(
    model: KFModel, readings: dict[int, list[tuple[int, np.ndarray]]], n_steps: int
) -> tuple[list[tuple[np.ndarray, np.ndarray]], dict[str, int]]:
    """An ordinary filterpy filter that sees every reading at its true step, sensors in model order.

    Gating (if a sensor has a gate) is decided on the prior residual, as the estimator documents.
    Returns the posterior (x, P) of each step and the number of gated readings per sensor.
    """
    kf = KalmanFilter(dim_x=model.n, dim_z=1)
    kf.x = model.x0.reshape(-1, 1).copy()
    kf.P = model.P0.copy()
    kf.F = model.F.copy()
    kf.Q = model.Q.copy()
    gated = {s.name: 0 for s in model.sensors}
    out = []
    for k in range(n_steps):
        if k > 0:
            kf.predict()
        for i, z in sorted(readings.get(k, []), key=lambda t: t[0]):
            s = model.sensors[i]
            if s.gate is not None:
                y = z - s.H @ kf.x[:, 0]
                S = s.H @ kf.P @ s.H.T + s.R
                if np.sqrt(y @ np.linalg.solve(S, y)) > s.gate:
                    gated[s.name] += 1
                    continue
            kf.update(z.reshape(-1, 1), R=s.R, H=s.H)  # filterpy 2.0.0: z must be a column with explicit H
        out.append((kf.x[:, 0].copy(), kf.P.copy()))
    return out, gated


def random_spd(rng: np.random.Generator, m: int, scale: float, floor: float) -> np.ndarray:
    a = rng.normal(size=(m, m))
    return scale * a @ a.T / m + floor * np.eye(m)


# --------------------------------------------------------------------------------------------------------
# 1. exactness property


def _check_exactness(data: st.DataObject, gating: bool) -> None:
    n = data.draw(st.integers(1, 3), label="n")
    n_sensors = data.draw(st.integers(1, 3), label="n_sensors")
    periods = [data.draw(st.integers(1, 4), label=f"period{i}") for i in range(n_sensors)]
    phases = [data.draw(st.integers(0, p - 1), label=f"phase{i}") for i, p in enumerate(periods)]
    delays = [data.draw(st.integers(0, 10), label=f"delay{i}") for i in range(n_sensors)]
    jitter = data.draw(st.integers(0, 2), label="jitter")  # per-reading extra delay: readings overtake
    dims = [data.draw(st.integers(1, n), label=f"m{i}") for i in range(n_sensors)]
    n_taken = data.draw(st.integers(1, 30), label="n_taken")
    extra_history = data.draw(st.integers(0, 2), label="extra_history")
    seed = data.draw(st.integers(0, 2**32 - 1), label="seed")
    rng = np.random.default_rng(seed)

    sensors = tuple(
        SensorModel(
            f"s{i}",
            rng.normal(size=(dims[i], n)),
            random_spd(rng, dims[i], 0.05, 0.01),
            gate=3.0 if gating else None,
        )
        for i in range(n_sensors)
    )
    model = KFModel(
        kind="custom",
        F=0.9 * np.eye(n) + 0.1 * rng.normal(size=(n, n)) / np.sqrt(n),
        Q=random_spd(rng, n, 0.01, 1e-4),
        x0=rng.normal(size=n),
        P0=random_spd(rng, n, 1.0, 0.1),
        C=np.eye(n),
        sensors=sensors,
    )
    max_delay = max(delays) + jitter
    est = Estimator(model, history_steps=max_delay + extra_history)

    # truth, readings at their taken step, and arrivals at taken + delay (+ jitter)
    x = model.x0 + rng.normal(size=n)
    taken: dict[int, list[tuple[int, np.ndarray]]] = {}
    arrivals: dict[int, list[tuple[int, int, np.ndarray]]] = {}
    arrival_of: list[tuple[int, int]] = []  # (taken_k, arrival_k)
    for k in range(n_taken):
        if k > 0:
            x = model.F @ x + rng.multivariate_normal(np.zeros(n), model.Q)
        for i, s in enumerate(sensors):
            if (k - phases[i]) % periods[i]:
                continue
            z = s.H @ x + rng.multivariate_normal(np.zeros(s.H.shape[0]), s.R)
            if gating and rng.random() < 0.15:
                z = z + 50.0 * np.sqrt(np.diag(s.R))  # a 50-sigma outlier
            a = k + delays[i] + int(rng.integers(0, jitter + 1))
            taken.setdefault(k, []).append((i, z))
            arrivals.setdefault(a, []).append((i, k, z))
            arrival_of.append((k, a))
    n_steps = n_taken + max_delay + 1
    ref, ref_gated = reference_run(model, taken, n_steps)

    checked = 0
    for k in range(n_steps):
        est.advance(k)
        batch = arrivals.get(k, [])
        for j in rng.permutation(len(batch)):  # random arrival order within a step
            i, tk, z = batch[j]
            status = est.add(f"s{i}", tk, z)
            assert status in ("applied", "gated")
            if not gating:
                assert status == "applied"
        if all(a <= k for t, a in arrival_of if t <= k):
            x_est, P_est = est.state()
            assert_close(x_est, ref[k][0])
            assert_close(P_est, ref[k][1])
            checked += 1
    assert checked >= 1  # the last step always qualifies
    counts = est.counts
    for i, s in enumerate(sensors):
        n_readings = sum(1 for readings in taken.values() for j, _ in readings if j == i)
        assert counts[s.name]["gated"] == ref_gated[s.name]
        assert counts[s.name]["applied"] == n_readings - ref_gated[s.name]
        assert sum(counts[s.name].values()) == n_readings


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_delayed_out_of_order_equals_in_order_filterpy(data: st.DataObject) -> None:
    _check_exactness(data, gating=False)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_delayed_out_of_order_equals_in_order_filterpy_with_gating(data: st.DataObject) -> None:
    _check_exactness(data, gating=True)


# --------------------------------------------------------------------------------------------------------
# 2. own predict/update vs filterpy


@pytest.mark.parametrize(
    "make_model",
    [
        lambda: bias_model(6),  # thesis variances: R_enc = 1e-9 against P ~ 1e-6
        lambda: thesis_model(6),
        lambda: constant_velocity_model(3, dt_s=0.008, q=4.0, encoder_velocity=True),
        lambda: constant_velocity_model(2, dt_s=0.01, q=1.0),
    ],
    ids=["bias", "thesis", "cv_with_velocity", "cv"],
)
def test_update_matches_filterpy_on_same_data(make_model) -> None:
    model = make_model()
    rng = np.random.default_rng(3)
    est = Estimator(model, history_steps=0)
    kf = KalmanFilter(dim_x=model.n, dim_z=1)
    kf.x = model.x0.reshape(-1, 1).copy()
    kf.P, kf.F, kf.Q = model.P0.copy(), model.F.copy(), model.Q.copy()
    truth = rng.normal(size=model.n)
    for k in range(300):
        if k > 0:
            kf.predict()
            est.advance(k)
            truth = truth + 1e-3 * rng.normal(size=model.n)
        for i, s in enumerate(model.sensors):
            if i == 1 and k % 3:  # iGPS about every third step (40 Hz vs 125 Hz)
                continue
            z = s.H @ truth + rng.multivariate_normal(np.zeros(s.H.shape[0]), s.R)
            assert est.add(s.name, k, z) == "applied"
            kf.update(z.reshape(-1, 1), R=s.R, H=s.H)
        x, P = est.state()
        assert_close(x, kf.x[:, 0])
        assert_close(P, kf.P)


def test_predict_only_matches_filterpy() -> None:
    model = constant_velocity_model(2, dt_s=0.01, q=1.0, x0=[0.1, 0.2, 1.0, -1.0])
    est = Estimator(model, history_steps=0)
    kf = KalmanFilter(dim_x=4, dim_z=1)
    kf.x = model.x0.reshape(-1, 1).copy()
    kf.P, kf.F, kf.Q = model.P0.copy(), model.F.copy(), model.Q.copy()
    for k in range(1, 50):
        kf.predict()
        est.advance(k)
    x, P = est.state()
    assert_close(x, kf.x[:, 0])
    assert_close(P, kf.P)
    np.testing.assert_allclose(x[:2], [0.1 + 0.49, 0.2 - 0.49], rtol=1e-12)  # q += qdot dt, 49 steps


def test_constant_velocity_q_is_filterpys_white_acceleration() -> None:
    dt = 0.008
    model = constant_velocity_model(3, dt_s=dt, q=2.5)
    expected = Q_discrete_white_noise(dim=2, dt=dt, var=2.5, block_size=3, order_by_dim=False)
    np.testing.assert_allclose(model.Q, expected, rtol=1e-14, atol=0)
    assert model.sensors[0].H.shape == (3, 6)
    assert constant_velocity_model(3, encoder_velocity=True).sensors[0].H.shape == (6, 6)


# --------------------------------------------------------------------------------------------------------
# 3. the thesis's filter tests (section 5.2, Tables 5.2-5.5)


def _thesis_fusion_rms(
    delays: tuple[int, int, int], use: tuple[int, ...] = (0, 1, 2)
) -> tuple[float, list[float]]:
    """A = H = I, Q = 1e-2 I; sensors R = 1e-2 I at f_o, f_o/2, f_o/4; real-time RMS error of the output."""
    n, n_steps, periods = 3, 3000, (1, 2, 4)
    rng = np.random.default_rng(2017)
    truth = np.cumsum(rng.normal(0.0, 0.1, size=(n_steps, n)), axis=0)  # random walk, Q = 1e-2
    sensors = tuple(SensorModel(f"sensor{i + 1}", np.eye(n), 1e-2 * np.eye(n)) for i in use)
    model = KFModel("custom", np.eye(n), 1e-2 * np.eye(n), np.zeros(n), np.eye(n), np.eye(n), sensors)
    est = Estimator(model, history_steps=max(delays))
    arrivals: dict[int, list[tuple[str, int, np.ndarray]]] = {}
    raw_errors: list[list[np.ndarray]] = []
    for i in use:
        errors = []
        for k in range(0, n_steps, periods[i]):
            v = rng.normal(0.0, 0.1, size=n)
            errors.append(v)
            arrivals.setdefault(k + delays[i], []).append((f"sensor{i + 1}", k, truth[k] + v))
        raw_errors.append(errors)
    out = np.empty((n_steps, n))
    for k in range(n_steps):
        est.advance(k)
        for name, tk, z in arrivals.get(k, []):
            assert est.add(name, tk, z) == "applied"
        out[k] = est.output()[0]  # what the filter reports at step k, with the readings available at k

    def rms(e: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.square(e))))

    return rms(out[50:] - truth[50:]), [rms(np.array(e)) for e in raw_errors]


def test_thesis_multirate_fusion_beats_each_sensor() -> None:
    fused, raw = _thesis_fusion_rms((0, 0, 0))
    single_kf, _ = _thesis_fusion_rms((0, 0, 0), use=(0,))
    assert all(fused < r for r in raw), (fused, raw)  # ~0.066 vs ~0.1
    assert fused < 0.9 * single_kf  # the slower sensors do help: ~0.066 vs ~0.078


def test_thesis_delayed_fusion_close_to_undelayed() -> None:
    undelayed, _ = _thesis_fusion_rms((0, 0, 0))
    delayed, raw = _thesis_fusion_rms((0, 5, 10))
    assert all(delayed < r for r in raw)
    # with Q = R a reading 5-10 steps old carries little about the present: the real-time output is close to
    # the sensor-1-only filter (~0.078); once the readings have arrived the re-filtered past equals the
    # undelayed filter exactly (the exactness property)
    assert undelayed <= delayed <= 1.2 * undelayed, (undelayed, delayed)


# --------------------------------------------------------------------------------------------------------
# 4. bias model vs thesis model


def test_thesis_default_steady_state_gains() -> None:
    gains = steady_state_gains(thesis_model(6))
    k_enc, k_igps = np.diag(gains["encoder"]), np.diag(gains["igps"])
    np.testing.assert_allclose(k_enc, 0.999002, rtol=1e-5)
    np.testing.assert_allclose(k_igps, 9.980e-4, rtol=1e-3)
    np.testing.assert_allclose(k_igps / k_enc, 1e-9 / 1e-6, rtol=5e-3)  # ~R_enc / R_igps
    off_diag = gains["igps"] - np.diag(k_igps)
    assert np.all(off_diag == 0.0)


def test_bias_default_steady_state_gains() -> None:
    gains = steady_state_gains(bias_model(1))
    k_bias_igps = gains["igps"][1, 0]
    np.testing.assert_allclose(k_bias_igps, 0.0311, rtol=1e-2)  # sqrt(q_bias / R_igps) ~ 0.032
    assert abs(gains["encoder"][1, 0]) < 1e-4  # the encoder barely moves b
    # iGPS every third step (125 Hz filter, ~40 Hz iGPS), as in the bias_model docstring
    est = Estimator(bias_model(1), history_steps=0)
    for k in range(3001):
        est.advance(k)
        est.add("encoder", k, [0.0])
        if k % 3 == 0:
            est.add("igps", k, [0.0])
    np.testing.assert_allclose(np.sqrt(est.state()[1][1, 1]), 2.3e-4, rtol=1e-2)  # right after an iGPS update


def _offset_scenario(n_steps: int = 1500):
    n = 6
    rng = np.random.default_rng(5)
    t = np.arange(n_steps) / 125.0
    q_m = 0.3 * np.sin(2 * np.pi * 0.2 * t)[:, None] * np.linspace(0.5, 1.5, n) + 0.1  # motor side
    b_true = np.array([2e-3, -1.5e-3, 1e-3, 3e-3, -2e-3, 1e-3])  # link-side offset, rad
    z_enc = q_m + 3.16e-5 * rng.normal(size=(n_steps, n))  # R = 1e-9
    z_igps = q_m + b_true + 1e-3 * rng.normal(size=(n_steps, n))  # R = 1e-6, taken every 3rd step
    return q_m, b_true, z_enc, z_igps


def _run_models(model: KFModel, z_enc: np.ndarray, z_igps: np.ndarray) -> tuple[np.ndarray, Estimator]:
    est = Estimator(model, history_steps=4)
    out = np.empty_like(z_enc)
    for k in range(z_enc.shape[0]):
        est.advance(k)
        est.add("encoder", k, z_enc[k])
        if k % 3 == 0 and k >= 2:
            est.add("igps", k - 2, z_igps[k - 2])  # 2 steps late
        out[k] = est.output()[0]
    return out, est


def test_bias_model_recovers_offset_thesis_model_sits_on_encoder() -> None:
    q_m, b_true, z_enc, z_igps = _offset_scenario()
    x0 = z_enc[0]
    out_bias, est_bias = _run_models(bias_model(6, q_bias=1e-11, x0=x0), z_enc, z_igps)
    out_thesis, _ = _run_models(thesis_model(6, x0=x0), z_enc, z_igps)
    q_true = q_m + b_true
    b_est, P_est = est_bias.state()
    sigma_b = np.sqrt(np.diag(P_est)[6:])  # ~7.5e-5 rad after 1500 steps
    assert np.all(np.abs(b_est[6:] - b_true) < 4 * sigma_b)  # offsets of 1-3 mrad recovered to < 0.3 mrad
    assert np.max(sigma_b) < 1e-4
    late = slice(1000, None)
    err_bias = out_bias[late] - q_true[late]
    err_thesis = np.abs(out_thesis[late] - q_true[late])
    rms_bias, rms_thesis = np.sqrt(np.mean(err_bias**2)), np.sqrt(np.mean(err_thesis**2))
    assert rms_bias < 0.1 * rms_thesis  # ~9e-5 vs ~2e-3 rad: the bias model's output follows the link side
    # the thesis model's output stays on the encoder reading (within a few % of the offset) ...
    assert np.max(np.abs(out_thesis[late] - z_enc[late]) / np.abs(b_true)) < 0.05
    # ... so its error against the true angles is (almost) the whole offset
    np.testing.assert_allclose(np.mean(err_thesis, axis=0) / np.abs(b_true), 1.0, atol=0.02)
    assert np.min(err_thesis / np.abs(b_true)) > 0.8  # encoder noise (3e-5) on a 1e-3 offset


def test_bias_model_default_q_bias_tracks_offset_on_average() -> None:
    q_m, b_true, z_enc, z_igps = _offset_scenario(2000)
    out, est = _run_models(bias_model(6, x0=z_enc[0]), z_enc, z_igps)
    mean_err = np.mean(out[1000:] - (q_m + b_true)[1000:], axis=0)
    assert np.max(np.abs(mean_err)) < 3e-4
    assert est.output()[1].shape == (6, 6)


# --------------------------------------------------------------------------------------------------------
# 5. statuses


def test_rejections_gating_and_counts() -> None:
    model = thesis_model(1, r_igps=1e-6, gate_igps=5.0, x0=[0.0], p0=1e-6)
    est = Estimator(model, history_steps=3)
    est.advance(10)
    assert est.step == 10
    assert est.add("igps", 6, [0.0]) == "rejected_old"  # 10 - 3 = 7 is the oldest kept step
    assert est.add("igps", -1, [0.0]) == "rejected_old"
    assert est.add("igps", 7, [0.0]) == "applied"
    assert est.add("igps", 11, [0.0]) == "rejected_future"
    _, P = est.state()
    sigma = float(np.sqrt(P[0, 0] + 1e-6))  # sqrt(S)
    x_before = est.state()[0]
    assert est.add("igps", 10, [50.0 * sigma]) == "gated"
    np.testing.assert_array_equal(est.state()[0], x_before)  # not applied
    assert est.add("igps", 10, [0.5 * sigma]) == "applied"  # replaces the gated one at step 10 (downsampling)
    assert est.add("encoder", 10, [0.0]) == "applied"
    assert est.counts == {
        "encoder": {"applied": 1, "gated": 0, "downsampled": 0, "rejected_old": 0, "rejected_future": 0},
        "igps": {"applied": 2, "gated": 0, "downsampled": 1, "rejected_old": 2, "rejected_future": 1},
    }
    assert set(STATUSES) == set(est.counts["igps"])


def test_downsampling_keeps_latest_taken_reading() -> None:
    model = thesis_model(1, x0=[0.0], p0=1.0)
    # a 500 Hz encoder on a 125 Hz filter: four readings per step, stamps in sensor ticks
    est = Estimator(model, history_steps=2)
    assert est.add("encoder", 0, [0.10], stamp=0) == "applied"
    assert est.add("encoder", 0, [0.30], stamp=3) == "applied"
    assert est.add("encoder", 0, [0.20], stamp=2) == "downsampled"  # arrived later, taken earlier
    assert est.add("encoder", 0, [0.25], stamp=1) == "downsampled"
    ref = Estimator(model, history_steps=2)
    ref.add("encoder", 0, [0.30])
    for a, b in zip(est.state(), ref.state(), strict=True):
        np.testing.assert_array_equal(a, b)
    assert est.counts["encoder"]["downsampled"] == 3
    assert est.counts["encoder"]["applied"] == 1
    # without stamps the later-added reading is kept
    est.advance(1)
    est.add("encoder", 1, [0.4])
    est.add("encoder", 1, [0.5])
    ref.advance(1)
    ref.add("encoder", 1, [0.5])
    np.testing.assert_array_equal(est.state()[0], ref.state()[0])


def test_gating_is_recomputed_on_replay() -> None:
    # sensor "b" alone sees a jump of 5 with S = 2 -> d = 3.5 > 3: gated; once the precise sensor "a" (earlier
    # in canonical order) reports the same jump, the replay applies "b" (d ~ 0)
    model = KFModel(
        kind="custom",
        F=np.eye(1),
        Q=np.zeros((1, 1)),
        x0=np.zeros(1),
        P0=np.eye(1),
        C=np.eye(1),
        sensors=(
            SensorModel("a", np.eye(1), 1e-4 * np.eye(1)),
            SensorModel("b", np.eye(1), np.eye(1), gate=3.0),
        ),
    )
    est = Estimator(model, history_steps=5)
    est.advance(3)
    assert est.add("b", 1, [5.0]) == "gated"
    assert est.counts["b"]["gated"] == 1
    assert est.add("a", 1, [5.0]) == "applied"  # delayed, earlier in canonical order: replays step 1
    assert est.counts["b"] == {
        "applied": 1,
        "gated": 0,
        "downsampled": 0,
        "rejected_old": 0,
        "rejected_future": 0,
    }
    ref, gated = reference_run(model, {1: [(0, np.array([5.0])), (1, np.array([5.0]))]}, 4)
    assert gated == {"a": 0, "b": 0}
    assert_close(est.state()[0], ref[3][0])
    assert_close(est.state()[1], ref[3][1])
    # the same at the current step: "a" arrives after "b" but is applied before it (canonical order)
    est_now = Estimator(model, history_steps=0)
    assert est_now.add("b", 0, [5.0]) == "gated"
    assert est_now.add("a", 0, [5.0]) == "applied"
    assert est_now.counts["b"]["applied"] == 1
    ref_now, _ = reference_run(model, {0: [(0, np.array([5.0])), (1, np.array([5.0]))]}, 1)
    assert_close(est_now.state()[0], ref_now[0][0])


# --------------------------------------------------------------------------------------------------------
# 6. dropout


def test_dropout_covariance_grows_then_recovers() -> None:
    model = bias_model(6)
    est = Estimator(model, history_steps=0)
    rng = np.random.default_rng(11)
    traces = []
    for k in range(400):
        est.advance(k)
        est.add("encoder", k, 1e-4 * rng.normal(size=6))
        if not 150 <= k < 250:  # iGPS dropout for 100 steps (0.8 s)
            est.add("igps", k, 1e-3 * rng.normal(size=6))
        traces.append(np.trace(est.state()[1]))
    gap = np.array(traces[150:250])
    assert np.all(np.diff(gap) > 0)  # only predictions: the unobserved offset's variance grows every step
    assert traces[249] > 1.5 * traces[149]
    assert traces[399] < 0.8 * traces[249]  # and shrinks again when the iGPS returns
    np.testing.assert_allclose(traces[399], traces[149], rtol=0.05)


def test_no_readings_only_predicts() -> None:
    model = thesis_model(2, q=1e-3, p0=0.0, x0=[0.1, 0.2])
    est = Estimator(model, history_steps=1)
    est.advance(100)
    x, P = est.state()
    np.testing.assert_array_equal(x, [0.1, 0.2])
    np.testing.assert_allclose(P, 100 * 1e-3 * np.eye(2), rtol=1e-12)  # P_k = P0 + k Q
    est.advance(100)  # same step: no-op
    assert est.step == 100
    with pytest.raises(ValueError, match="backwards"):
        est.advance(99)


# --------------------------------------------------------------------------------------------------------
# 7. validation


def test_non_psd_r_is_rejected() -> None:
    with pytest.raises(
        ValueError, match=r"R of sensor 'igps' is not symmetric positive semi-definite \(min eigen"
    ):
        SensorModel("igps", np.eye(2), np.diag([1e-6, -1e-3]))
    with pytest.raises(ValueError, match="r_igps must be finite and >= 0"):
        thesis_model(6, r_igps=-1e-6)


def test_asymmetric_q_is_rejected() -> None:
    Q = np.array([[1.0, 0.1], [0.0, 1.0]])
    with pytest.raises(ValueError, match=r"^Q is not symmetric positive semi-definite"):
        KFModel("custom", np.eye(2), Q, np.zeros(2), np.eye(2), np.eye(2), ())
    with pytest.raises(ValueError, match=r"^P0 is not symmetric positive semi-definite"):
        KFModel("custom", np.eye(2), np.eye(2), np.zeros(2), -np.eye(2), np.eye(2), ())


def test_dimension_mismatches_are_rejected() -> None:
    igps = SensorModel("igps", np.eye(6), np.eye(6))
    with pytest.raises(ValueError, match="sensor 'igps': H has 6 columns, state has 12"):
        KFModel("custom", np.eye(12), np.eye(12), np.zeros(12), np.eye(12), np.eye(12), (igps,))
    with pytest.raises(ValueError, match=r"R of sensor 'enc' has shape \(2, 2\), expected \(3, 3\)"):
        SensorModel("enc", np.eye(3), np.eye(2))
    with pytest.raises(ValueError, match=r"^F has shape"):
        KFModel("custom", np.eye(3), np.eye(2), np.zeros(2), np.eye(2), np.eye(2), ())
    with pytest.raises(ValueError, match="C has 3 columns, state has 2"):
        KFModel("custom", np.eye(2), np.eye(2), np.zeros(2), np.eye(2), np.eye(3), ())
    with pytest.raises(ValueError, match="q must be a scalar or have one entry per joint"):
        bias_model(6, q=[1e-6] * 5)
    with pytest.raises(ValueError, match="used more than once"):
        KFModel("custom", np.eye(6), np.eye(6), np.zeros(6), np.eye(6), np.eye(6), (igps, igps))
    with pytest.raises(ValueError, match="kind must be one of"):
        KFModel("kalman", np.eye(6), np.eye(6), np.zeros(6), np.eye(6), np.eye(6), (igps,))


def test_estimator_argument_errors() -> None:
    model = thesis_model(6)
    with pytest.raises(ValueError, match="history_steps must be >= 0"):
        Estimator(model, history_steps=-1)
    est = Estimator(model, history_steps=2)
    with pytest.raises(ValueError, match="unknown sensor 'lidar'"):
        est.add("lidar", 0, np.zeros(6))
    with pytest.raises(ValueError, match=r"z of sensor 'igps' has shape \(5,\), expected \(6,\)"):
        est.add("igps", 0, np.zeros(5))
    with pytest.raises(ValueError, match="non-finite"):
        est.add("igps", 0, np.full(6, np.nan))
    assert est.add("igps", 0, np.zeros((6, 1))) == "applied"  # a column vector is accepted
    with pytest.raises(ValueError, match="gate of sensor 'igps' must be > 0"):
        SensorModel("igps", np.eye(1), np.eye(1), gate=0.0)


def test_models_are_frozen_read_only_copies() -> None:
    H = np.eye(2)
    s = SensorModel("a", H, np.eye(2))
    H[0, 0] = 5.0
    assert s.H[0, 0] == 1.0
    with pytest.raises(ValueError, match="read-only"):
        s.R[0, 0] = 2.0
    m = bias_model(2, x0=[0.1, 0.2])
    np.testing.assert_array_equal(m.x0, [0.1, 0.2, 0.0, 0.0])
    np.testing.assert_array_equal(m.C, [[1, 0, 1, 0], [0, 1, 0, 1]])


def test_output_of_bias_model_is_motor_angle_plus_offset() -> None:
    model = bias_model(2, x0=[0.1, 0.2, 0.01, -0.02], p0=0.0, p0_bias=0.0, q=0.0, q_bias=0.0)
    y, Py = Estimator(model, history_steps=0).output()
    np.testing.assert_allclose(y, [0.11, 0.18], rtol=1e-15)
    np.testing.assert_array_equal(Py, np.zeros((2, 2)))


# --------------------------------------------------------------------------------------------------------
# history helpers and bench


def test_history_helpers() -> None:
    assert history_steps_for({"igps": 0.08, "encoder": 0.0}, 125.0) == 11  # 10 steps + 1 margin
    assert history_steps_for([0.08], 125.0, margin_steps=0) == 10
    assert history_steps_for([], 125.0) == 1
    assert check_history(0.1, {"igps": 0.08, "encoder": 0.0}) == []
    warnings = check_history(0.05, {"igps": 0.08, "encoder": 0.0})
    assert len(warnings) == 1
    assert "sensor 'igps'" in warnings[0] and "exceeds" in warnings[0]
    with pytest.raises(ValueError, match="delay of sensor 'igps'"):
        check_history(0.1, {"igps": -1.0})
    with pytest.raises(ValueError, match="history_s"):
        check_history(-0.1, [0.0])


def test_bench_runs() -> None:
    result = bench_estimator(repeats=20)
    assert set(result) == {"predict_update_us", "delayed_replay_10_us"}
    assert all(v > 0 for v in result.values())


def test_bias_rate_matches_filterpy_and_follows_a_drifting_offset_without_lag() -> None:
    from igps_cli.estimation.models.bias_rate import bias_rate_model

    # exact against filterpy on the same data, as every model
    model = bias_rate_model(2, dt_s=0.008)
    rng = np.random.default_rng(5)
    est = Estimator(model, history_steps=0)
    kf = KalmanFilter(dim_x=model.n, dim_z=2)
    kf.x = model.x0.reshape(-1, 1).copy()
    kf.P, kf.F, kf.Q = model.P0.copy(), model.F.copy(), model.Q.copy()
    for k in range(200):
        if k > 0:
            kf.predict()
            est.advance(k)
        for s in model.sensors:
            z = rng.normal(size=2) * 1e-3
            est.add(s.name, k, z)
            kf.update(z.reshape(-1, 1), R=s.R, H=s.H)
        x, P = est.state()
        assert_close(x, kf.x[:, 0])
        assert_close(P, kf.P)
    # an offset drifting at 1 mrad/s that only the iGPS sees (40 Hz, every third step): the random-walk
    # offset of the bias model lags behind it; its rate as a state follows it
    dt, n = 0.008, 2000
    lag = {}
    for name, m in (("bias", bias_model(1)), ("bias_rate", bias_rate_model(1, dt_s=dt))):
        e = Estimator(m, history_steps=0)
        out = []
        for k in range(n):
            if k:
                e.advance(k)
            e.add("encoder", k, np.zeros(1))
            if k % 3 == 0:
                e.add("igps", k, np.array([1e-3 * k * dt]))
            out.append(e.output()[0][0])
        lag[name] = abs(1e-3 * (n - 1) * dt - out[-1])
    assert lag["bias_rate"] < 0.05 * lag["bias"]


# --------------------------------------------------------------------------------------------------------
# the per-tick fast paths give the bits of the general ones


@pytest.fixture(params=["private gufunc", "public fallback"])
def solve_path(request, monkeypatch):
    """Both ways the filter solves: numpy's private gufunc, and the public function it falls back to."""
    from igps_cli.estimation import kernels

    if request.param == "public fallback":
        monkeypatch.setattr(kernels, "_GESV", None)
    else:
        assert kernels._GESV is not None  # this numpy has it, and it passed the import-time check
    return request.param


def test_the_filters_lu_solve_gives_np_linalg_solves_bits(solve_path) -> None:
    # The filter calls LAPACK's dgesv gufunc without np.linalg.solve's wrapper (a run solves 1,500 times):
    # the same routine, so the same bits, on systems as ill-scaled as the filter's (P ~ 1e-9 .. 1).
    rng = np.random.default_rng(7)
    for m, cols in ((6, 13), (6, 19), (12, 25), (1, 3)):
        for _ in range(200):
            A = rng.normal(size=(m, m))
            S = A @ A.T * 10.0 ** rng.integers(-10, 1) + rng.uniform(1e-12, 1e-6) * np.eye(m)
            rhs = rng.normal(size=(m, cols)) * 10.0 ** rng.integers(-9, 2)
            out = np.empty((m, cols))
            lu_solve(S, rhs, out)
            assert out.tobytes() == np.linalg.solve(S, rhs).tobytes()


def test_a_singular_innovation_covariance_is_an_error_naming_the_sensor(solve_path) -> None:
    # nothing uncertain and a noiseless sensor: S = H P H' + R = 0
    model = KFModel(
        kind="custom",
        F=np.eye(2),
        Q=np.zeros((2, 2)),
        x0=np.zeros(2),
        P0=np.zeros((2, 2)),
        C=np.eye(2),
        sensors=(SensorModel("exact", np.eye(2), np.zeros((2, 2))),),
    )
    est = Estimator(model, history_steps=2)
    with pytest.raises(np.linalg.LinAlgError, match="'exact'.*singular"):
        est.add("exact", 0, [1.0, 2.0])


@pytest.mark.parametrize("make_model", [bias_model, thesis_model, constant_velocity_model])
def test_add_own_is_add_without_the_checks(make_model) -> None:
    # The estimation stage's entry: the same state, to the bit, and the same statuses and counts as the
    # public add, through current, delayed, replacing and too-old readings.
    model = make_model(6)
    rng = np.random.default_rng(11)
    public, own = Estimator(model, history_steps=4), Estimator(model, history_steps=4)
    enc, igps = own.index("encoder"), own.index("igps")
    for k in range(120):
        public.advance(k)
        own.advance(k)
        readings = [("encoder", enc, k, rng.normal(size=6) * 1e-3)]
        if k % 3 == 0:  # late by 0..6 steps: some replay, some are too old
            readings.append(("igps", igps, k - int(rng.integers(0, 7)), rng.normal(size=6) * 1e-3))
        if k % 10 == 5:  # a second reading of the same step replaces the first
            readings.append(("encoder", enc, k, rng.normal(size=6) * 1e-3))
        for name, i, taken, z in readings:
            assert public.add(name, taken, z) == own.add_own(i, taken, z.copy())
        for a, b in zip(public.state(), own.state(), strict=True):
            assert a.tobytes() == b.tobytes()
        assert public.output_mean().tobytes() == own.output()[0].tobytes()
    assert public.counts == own.counts
    assert own.counts["igps"]["rejected_old"] > 0 and own.counts["encoder"]["downsampled"] > 0
    with pytest.raises(ValueError, match="unknown sensor"):
        own.index("lidar")


@pytest.mark.parametrize(
    "model",
    [
        bias_model(6, gate_igps=3.0),
        thesis_model(6),
        constant_velocity_model(6, encoder_velocity=True),
        bias_rate_model(6, gate_igps=3.0),
    ],
    ids=["bias", "thesis", "constant_velocity", "bias_rate"],
)
def test_the_block_selection_update_is_the_matrix_products_to_the_bit(model) -> None:
    # Every shipped model's H is made of identity and zero blocks and its R is diagonal, so the update
    # selects and adds instead of multiplying by H and R: x and P must be the products' to the last bit
    # (zeros' signs included), through multi-rate, late and gated readings.
    rng = np.random.default_rng(23)
    fast, general = Estimator(model, history_steps=6), Estimator(model, history_steps=6)
    assert all(w.blocks is not None and w.r_diag is not None for w in fast._work)
    for w in general._work:
        w.blocks = w.r_diag = None  # the plain products of every H and R
    q, offset = np.zeros(6), rng.normal(0.0, 2e-3, 6)
    m_enc = model.sensors[0].H.shape[0]
    for k in range(600):
        fast.advance(k)
        general.advance(k)
        q = q + rng.normal(0.0, 1e-3, 6)
        readings = [("encoder", k, np.concatenate([q, rng.normal(0.0, 1e-2, m_enc - 6)]))]
        if k % 3 == 0:
            outlier = rng.normal(0.0, 0.1, 6) if rng.random() < 0.05 else 0.0
            readings.append(("igps", k - int(rng.integers(0, 8)), q + offset + outlier))
        for name, taken, z in readings:
            assert fast.add(name, taken, z) == general.add(name, taken, z)
        for a, b in zip(fast.state(), general.state(), strict=True):
            assert a.tobytes() == b.tobytes()
    assert fast.counts == general.counts


@pytest.mark.parametrize("copy_of", ["deepcopy", "pickle"])
def test_a_copied_estimator_goes_on_like_the_original(copy_of) -> None:
    # The update works on views of the state and of its buffers; a copy (a sweep may pickle one) must get
    # views of its own arrays, not stale copies of the original's.
    import copy
    import pickle

    rng = np.random.default_rng(29)
    est = Estimator(bias_model(6, gate_igps=3.0), history_steps=4)
    for k in range(10):
        est.advance(k)
        est.add("encoder", k, rng.normal(size=6) * 1e-3)
    twin = copy.deepcopy(est) if copy_of == "deepcopy" else pickle.loads(pickle.dumps(est))
    for k in range(10, 40):
        readings = [("encoder", k, rng.normal(size=6) * 1e-3), ("igps", k - k % 4, rng.normal(size=6) * 1e-3)]
        for e in (est, twin):
            e.advance(k)
            for name, taken, z in readings:
                e.add(name, taken, z)
        for a, b in zip(est.state(), twin.state(), strict=True):
            assert a.tobytes() == b.tobytes()
    assert twin.counts == est.counts and twin.counts["igps"]["applied"] > 0


@pytest.mark.parametrize("make_model", [bias_model, thesis_model, bias_rate_model])
def test_late_readings_give_the_on_time_filters_state_to_the_bit(make_model) -> None:
    # A late reading re-runs its step from the state stored before its sensor (or the prior) and every
    # later step from its prior: the same operations on the same numbers as a filter that had every
    # reading on time, so, once the late ones are in, the same bits. Readings arrive up to 5 steps late,
    # out of order, sometimes twice for one step (the later-added one kept), some encoder steps late too.
    rng = np.random.default_rng(31)
    model = make_model(6)
    late, on_time = Estimator(model, history_steps=6), Estimator(model, history_steps=0)
    pending: list[tuple[int, str, int, np.ndarray]] = []  # (arrival step, sensor, taken step, z)
    for k in range(300):
        taken = [("encoder", rng.normal(size=6) * 1e-3, int(rng.integers(0, 3)) if k % 7 == 0 else 0)]
        if k % 3 == 0:
            taken.append(("igps", rng.normal(size=6) * 1e-3, int(rng.integers(0, 6))))
        if k % 11 == 0:
            taken.append(("igps", rng.normal(size=6) * 1e-3, int(rng.integers(0, 6))))
        late.advance(k)
        on_time.advance(k)
        for name, z, delay in sorted(taken, key=lambda t: t[2]):  # on time: by taken order, as arrived
            on_time.add(name, k, z)
            pending.append((k + delay, name, k, z))
        for item in [p for p in pending if p[0] == k]:
            late.add(item[1], item[2], item[3])
        pending = [p for p in pending if p[0] > k]
        if all(p[2] > k for p in pending):  # nothing taken by now is still in flight
            for a, b in zip(late.state(), on_time.state(), strict=True):
                assert a.tobytes() == b.tobytes()


def test_the_names_the_filter_module_held_before_its_split_still_import_from_it() -> None:
    from igps_cli.estimation import filter as E
    from igps_cli.estimation import kernels, kf_model

    assert E._lu_solve is kernels.lu_solve
    for name in ("KFModel", "SensorModel", "check_n_joints", "check_psd", "initial_state", "per_joint"):
        assert getattr(E, name) is getattr(kf_model, name), name
    assert E.steady_state_gains is kf_model.steady_state_gains
