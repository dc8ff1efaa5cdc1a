"""One kf-test run: truth and sensors simulated, the estimator fed in arrival order, errors measured.

The run folder gets ``scenario.yaml`` (the resolved config), ``log.mcap``, ``summary.json`` and ``kf.png``
(the last two from ``igps_cli.experiments.kftest.report``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from igps_cli.errors import ConfigError, IgpsError, name_source
from igps_cli.estimation.filter import Estimator, check_history
from igps_cli.experiments.kftest.config import (
    KfTestConfig,
    SineSignal,
    build_model,
    covariance_matrix,
    to_yaml,
)
from igps_cli.experiments.kftest.report import log_metadata, plot, run_summary
from igps_cli.io.run_folder import LOG_NAME, MIN_FREE_BYTES, create_unique_folder, write_json, write_text
from igps_cli.metrics import rms
from igps_cli.signals import Interrupted, check_stop

if TYPE_CHECKING:
    from igps_cli.estimation.kf_model import KFModel
    from igps_cli.io.recorder import RecorderLike

__all__ = ["KfSensorResult", "KfTestResult", "run_kf_test"]

_NS_PER_S = 1_000_000_000

# ----------------------------------------------------------------------------------------------------------
# results


@dataclass(frozen=True, eq=False)
class KfSensorResult:
    """One sensor's schedule, readings and errors.

    Attributes:
        name: Sensor name (estimator and table).
        topic: Its log topic, ``/kf/sensor_<i>``.
        rate_hz: Readings per second, ``f_o / divisor``.
        divisor: Output steps between readings.
        delay_steps: Steps from taken to arrived.
        rms: RMS error of its readings against the truth at the step each was taken (about sqrt(r)).
        rms_hold: RMS error of "use the latest arrived reading" against the truth now, over the steps after
            its first arrival: what this sensor alone gives a controller, delay and gaps included.
        taken_k: (M,) steps the readings were taken at.
        arrived_k: (M,) steps they arrive at (may be past the end: in flight when the run stops).
        z: (M, dim) the readings.
        counts: ``taken``, ``arrived``, ``in_flight_at_end`` and the estimator's statuses (live filter).
    """

    name: str
    topic: str
    rate_hz: float
    divisor: int
    delay_steps: int
    rms: float
    rms_hold: float
    taken_k: np.ndarray
    arrived_k: np.ndarray
    z: np.ndarray
    counts: dict[str, int]


@dataclass(frozen=True, eq=False)
class KfTestResult:
    """What one kf-test run produced (arrays are read-only; ``summary`` is summary.json's content).

    Attributes:
        config: The validated config.
        summary: The summary dict (status, RMS per sensor and fused, counts, seed, versions, wall time).
        run_dir: The run folder, or None when ``write=False``.
        t_s: (N,) time of each step, ``k / f_o``.
        truth: (N, dim) the true value.
        estimate: (N, dim) the live filter output at each step, from what had arrived by then.
        estimate_final: (N, dim) the filter output at each step once every reading taken up to it is in.
        std: (N, dim) the live filter's standard deviation, sqrt(diag P).
        sensors: One entry per sensor, in config order.
        rms: RMS error of ``estimate`` (the headline).
        rms_final: RMS error of ``estimate_final``.
        rms_predicted: RMS the live filter expects, ``sqrt(mean(diag P))``; equal to ``rms`` up to sampling
            noise when the truth is the random walk the filter assumes.
        warnings: E.g. a delay longer than the estimator's history (those readings are rejected).
    """

    config: KfTestConfig
    summary: dict[str, Any]
    run_dir: Path | None
    t_s: np.ndarray
    truth: np.ndarray
    estimate: np.ndarray
    estimate_final: np.ndarray
    std: np.ndarray
    sensors: tuple[KfSensorResult, ...]
    rms: float
    rms_final: float
    rms_predicted: float
    warnings: tuple[str, ...]

    def rms_by_sensor(self) -> dict[str, float]:
        """Sensor name -> RMS error of its readings."""
        return {s.name: s.rms for s in self.sensors}

    def rows(self) -> list[tuple[str, float, float, float]]:
        """Table rows ``(sensor, rate_hz, delay_s, rms)``: each sensor, then ``"fused (KF)"`` at f_o.

        The fused row's delay is 0: the live estimate is available at every step without waiting.
        """
        f_o = self.config.output_rate_hz
        out = [(s.name, s.rate_hz, s.delay_steps / f_o, s.rms) for s in self.sensors]
        out.append(("fused (KF)", float(f_o), 0.0, self.rms))
        return out


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _noise(rng: np.random.Generator, cov: np.ndarray, count: int) -> np.ndarray:
    """``count`` draws of N(0, cov); a symmetric square root keeps PSD (singular) covariances valid."""
    w, v = np.linalg.eigh(cov)
    root = (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T
    return rng.standard_normal((count, cov.shape[0])) @ root.T


def _truth(cfg: KfTestConfig, rng: np.random.Generator) -> np.ndarray:
    n, dim = cfg.steps, cfg.dim
    sig = cfg.true_signal
    if isinstance(sig, SineSignal):
        t = np.arange(n) / cfg.output_rate_hz
        x = sig.offset + sig.amplitude * np.sin(2.0 * math.pi * sig.frequency_hz * t + sig.phase_rad)
        return np.repeat(x[:, None], dim, axis=1)
    q = covariance_matrix(sig.q if sig.q is not None else cfg.q, dim)
    steps = np.vstack([np.full((1, dim), sig.x0), _noise(rng, q, n - 1)])
    return np.cumsum(steps, axis=0)  # x_0 = x0, x_k = x_{k-1} + w_k


# ----------------------------------------------------------------------------------------------------------
# the run


def run_kf_test(
    cfg: KfTestConfig, *, out_dir: Path | None = None, write: bool = True, source: str | None = None
) -> KfTestResult:
    """Simulate truth and sensors, run the estimator on the readings in arrival order, measure, log, plot.

    Args:
        cfg: The validated config (:func:`load_kf_test`).
        out_dir: Parent folder of the run folder (default: the config's ``output.dir``).
        write: False keeps only the numbers (no run folder, log or plot), e.g. for tests and sweeps.
        source: the kf-test file the run's errors name first, as validation's do (``configs/kf_x.yaml:
            ...``); None names the test's ``name`` instead.

    Returns:
        The arrays, RMS errors and the summary (also written to ``summary.json`` in the run folder together
        with ``log.mcap``, ``scenario.yaml`` and ``kf.png``).

    Raises:
        ConfigError: the model is refused, or the filter hits a singular innovation covariance (q, p0 and r
            all degenerate).
        OutputError: the run folder cannot be made or written.
    """
    wall0 = time.perf_counter()
    where = cfg.name if source is None else source
    model = build_model(cfg, where)
    run_dir = (
        create_unique_folder(
            Path(out_dir or cfg.output.dir), f"{cfg.name}-kf-test", min_free_bytes=MIN_FREE_BYTES
        )
        if write
        else None
    )
    if run_dir is not None:
        write_text(run_dir / "scenario.yaml", to_yaml(cfg))
        # As a scenario run's: replaced when the run ends, however it ends; one that still says "running"
        # belongs to a process killed outright (SIGKILL, the OOM killer), which no handler outlives.
        write_json(run_dir / "summary.json", run_summary(cfg, None, "running", None, 0.0, versions=write))
    status, error, result = "complete", None, None
    try:
        result = _simulate(cfg, model, run_dir)
    except BaseException as e:
        stopped = (KeyboardInterrupt, Interrupted)
        stop = isinstance(e, stopped)
        if isinstance(e, IgpsError):
            name_source(e, where)  # before summary.json keeps the message: the same text as the user's
        status, error = ("interrupted" if stop else "failed"), (f"interrupted ({e})" if stop else str(e))
        raise
    finally:
        summary = run_summary(cfg, result, status, error, time.perf_counter() - wall0, versions=write)
        if run_dir is not None:
            write_json(run_dir / "summary.json", summary)
    assert result is not None
    return KfTestResult(summary=summary, run_dir=run_dir, **result)


def _simulate(cfg: KfTestConfig, model: KFModel, run_dir: Path | None) -> dict[str, Any]:
    """The loop; returns the KfTestResult fields other than summary and run_dir."""
    from igps_cli.io.recorder import NullRecorder, Recorder

    n, dim, f_o = cfg.steps, cfg.dim, cfg.output_rate_hz
    n_sensors = len(cfg.sensors)
    names = tuple(s.name for s in model.sensors)
    rng_truth, *rng_sensors = (
        np.random.default_rng(s) for s in np.random.SeedSequence(cfg.seed).spawn(1 + n_sensors)
    )
    truth = _truth(cfg, rng_truth)

    # Each sensor's whole schedule, drawn up front from its own generator (independent of the others).
    taken, arrived, readings = [], [], []
    for i, s in enumerate(model.sensors):
        k = np.arange(0, n, cfg.divisor(i), dtype=np.int64)
        taken.append(k)
        arrived.append(k + cfg.delay(i))
        readings.append(truth[k] + _noise(rng_sensors[i], s.R, k.size))
    # What arrives at each step, in sensor order (the estimator's canonical order makes this irrelevant).
    arrivals: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    for i in range(n_sensors):
        for j in np.nonzero(arrived[i] < n)[0]:
            arrivals[arrived[i][j]].append((i, int(j)))

    history = cfg.history_steps()
    warnings = tuple(check_history(history / f_o, {names[i]: cfg.delay(i) / f_o for i in range(n_sensors)}))
    live = Estimator(model, history_steps=history)
    final = Estimator(model, history_steps=0)  # every reading at the step it was taken: nothing is late
    by_taken: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    for i in range(n_sensors):
        for j, k in enumerate(taken[i]):
            by_taken[k].append((i, j))

    estimate, estimate_final, var = np.empty((n, dim)), np.empty((n, dim)), np.empty((n, dim))
    joint_names = tuple(f"x{c}" for c in range(dim))
    topics = tuple(f"/kf/sensor_{i}" for i in range(n_sensors))
    ns = [k * _NS_PER_S // f_o for k in range(n)]  # exact integer nanoseconds of every step
    recorder: RecorderLike = (
        Recorder(run_dir / LOG_NAME, metadata=log_metadata(cfg))
        if run_dir is not None and cfg.output.log
        else NullRecorder()
    )
    try:
        with recorder as rec:
            for k in range(n):
                check_stop()  # a signal stops at a step boundary, with the log finalised
                live.advance(k)
                final.advance(k)
                rec.joint_state("/kf/true", ns[k], ns[k], joint_names, truth[k])
                for i, j in arrivals[k]:
                    tk = int(taken[i][j])
                    live.add(names[i], tk, readings[i][j])
                    rec.joint_state(topics[i], ns[tk], ns[k], joint_names, readings[i][j])
                for i, j in by_taken[k]:
                    final.add(names[i], k, readings[i][j])
                y, P = live.output()
                estimate[k], var[k] = y, np.diag(P)
                estimate_final[k] = final.output()[0]
                rec.joint_state("/kf/estimate", ns[k], ns[k], joint_names, y)
    except np.linalg.LinAlgError as e:
        # named after the test's file (or name) by run_kf_test, as every error of the run is
        raise ConfigError(f"{e}; make q, p0 or the sensors' r positive definite") from None

    counts = live.counts
    sensors = []
    for i in range(n_sensors):
        err = readings[i] - truth[taken[i]]
        # latest reading arrived by step k (a constant delay keeps arrival order = taken order)
        last = np.searchsorted(arrived[i], np.arange(n), side="right") - 1
        have = last >= 0
        hold = readings[i][last[have]] - truth[have]
        n_arrived = int(np.count_nonzero(arrived[i] < n))
        sensors.append(
            KfSensorResult(
                name=names[i],
                topic=topics[i],
                rate_hz=f_o / cfg.divisor(i),
                divisor=cfg.divisor(i),
                delay_steps=cfg.delay(i),
                rms=rms(err),
                rms_hold=rms(hold),
                taken_k=_readonly(taken[i]),
                arrived_k=_readonly(arrived[i]),
                z=_readonly(readings[i]),
                counts={
                    "taken": int(taken[i].size),
                    "arrived": n_arrived,
                    "in_flight_at_end": int(taken[i].size) - n_arrived,
                    **counts[names[i]],
                },
            )
        )
    out = {
        "config": cfg,
        "t_s": _readonly(np.arange(n) / f_o),
        "truth": _readonly(truth),
        "estimate": _readonly(estimate),
        "estimate_final": _readonly(estimate_final),
        "std": _readonly(np.sqrt(var)),
        "sensors": tuple(sensors),
        "rms": rms(estimate - truth),
        "rms_final": rms(estimate_final - truth),
        "rms_predicted": float(np.sqrt(np.mean(var))),
        "warnings": warnings,
    }
    if run_dir is not None:
        plot(out, run_dir / "kf.png", cfg.plot_s)
    return out
