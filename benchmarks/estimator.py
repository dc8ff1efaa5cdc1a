"""The filter's two hot paths timed alone: predict + update, and a delayed reading's rewind and replay."""

from __future__ import annotations

import time

import numpy as np

from igps_cli.estimation.filter import Estimator


def bench_estimator(*, repeats: int = 2000) -> dict[str, float]:
    """Median wall time, in microseconds, of the two hot paths of the 6-joint bias model (12 states).

    Returns:
        ``predict_update_us``: one ``advance`` (predict) plus one encoder ``add`` (update) at the current
        step;
        ``delayed_replay_10_us``: one iGPS ``add`` taken 10 steps ago, with encoder readings at every step in
        between (rewind to its step and 10 predict + 11 update replays).
    """
    rng = np.random.default_rng(0)
    from igps_cli.estimation.models.bias import bias_model

    model = bias_model(6)
    est = Estimator(model, history_steps=12)
    q = rng.normal(size=6)
    z_enc = [q + 3e-5 * rng.normal(size=6) for _ in range(64)]
    z_igps = [q + 1e-3 * rng.normal(size=6) for _ in range(64)]
    clock = time.perf_counter_ns
    t_pu: list[int] = []
    for k in range(1, repeats + 1):
        z = z_enc[k % 64]
        t0 = clock()
        est.advance(k)
        est.add("encoder", k, z)
        t_pu.append(clock() - t0)
    t_delay: list[int] = []
    k0 = est.step
    for j in range(1, repeats + 1):
        k = k0 + j
        est.advance(k)
        est.add("encoder", k, z_enc[k % 64])
        z = z_igps[k % 64]
        t0 = clock()
        est.add("igps", k - 10, z)
        t_delay.append(clock() - t0)
    return {
        "predict_update_us": float(np.median(t_pu)) / 1e3,
        "delayed_replay_10_us": float(np.median(t_delay)) / 1e3,
    }
