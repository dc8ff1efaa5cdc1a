"""The Kalman filter's own properties, from its model alone (no simulation): what ``tune-kf`` tabulates.

- **steady output deviation**: the standard deviation of the filter's output (the arm's joint angles) when
  the arm stands still and the sensors deliver noise of their R, after the filter has converged; the
  largest over the joints, rad.
- **response time**: after a unit step of the true joint angle, seen by every sensor at its rate and delay
  (noise-free), the time until the output stays within 5 % of the step; the slowest joint, s. This is the
  thesis's notion (both sensors measure the same angle).
- **offset response**: the same for a step that only the end-effector sensor sees (the arm deflects, the
  motors do not move): how fast the filter takes up what the encoders cannot see.

A point costs about a third of a second of CPU (4,125 filter steps with their rewinds: the two steps share
their rest), so a sweep computes them on its workers beside the closed-loop runs
(``igps_cli.experiments.executors``, task ``filter_properties``); they depend on the point, not the seed.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from igps_cli.estimation import filter as E
from igps_cli.estimation.models import build_filter_model
from igps_cli.names import ENCODER, IGPS

if TYPE_CHECKING:
    from igps_cli import config as C

#: the static drive (output deviation over its second half), the rest before a step, the step's window
STATIC_S, WARM_S, STEP_S = 8.0, 5.0, 10.0


def sensor_schedule(cfg: C.ScenarioConfig, dt_s: float) -> dict[str, tuple[int, int]]:
    """Per sensor: (every how many filter steps it reads, its delay in steps)."""
    igps = cfg.sensors.igps
    return {
        ENCODER: (max(1, round(1 / (cfg.sensors.encoder.rate_hz * dt_s))), 0),
        IGPS: (max(1, round(1 / (igps.rate_hz * dt_s))), round((igps.latency_s + igps.ik_delay_s) / dt_s)),
    }


@dataclass
class _Feed:
    """A filter fed by readings at their sensors' rates and delays, step by step; copied to branch off."""

    est: E.Estimator
    schedule: dict[str, tuple[int, int]]
    index: dict[str, int]
    k: int = 0
    #: readings taken but not yet arrived: arrival step -> [(sensor index, step taken, z)]
    arrivals: dict[int, list[tuple[int, int, np.ndarray]]] = field(default_factory=dict)

    @classmethod
    def start(cls, model: E.KFModel, schedule: dict[str, tuple[int, int]], history: int) -> _Feed:
        est = E.Estimator(model, history_steps=history)
        return cls(est, schedule, {name: est.index(name) for name in schedule})

    def run(self, steps: int, truth: Callable[[int, str], np.ndarray]) -> np.ndarray:
        """The outputs (steps, 6) of the next ``steps`` filter steps, fed ``truth(k, sensor)``."""
        est, arrivals = self.est, self.arrivals
        out = np.zeros((steps, 6))
        for row in range(steps):
            k = self.k
            for name, (every, delay) in self.schedule.items():
                if k % every == 0:
                    z = np.asarray(truth(k, name), dtype=np.float64)
                    arrivals.setdefault(k + delay, []).append((self.index[name], k, z))
            est.advance(k)
            # The stage's entry (add_own, output_mean): the readings are made here, finite and never changed,
            # so the public checks and copies, and the output covariance nobody reads, are skipped (the same
            # state to the bit: tests/test_estimator.py).
            for i, taken, z in arrivals.pop(k, []):
                est.add_own(i, taken, z)
            out[row] = est.output_mean()[:6]
            self.k = k + 1
        return out


def filter_properties(cfg: C.ScenarioConfig, seed: int = 0) -> dict[str, float]:
    """Steady output deviation (rad) and the two 5 % response times (s) of the scenario's filter."""
    dt = 1.0 / cfg.controller.rate_hz
    model = build_filter_model(cfg.kf, dt)
    schedule = sensor_schedule(cfg, dt)
    history = max(2, max(d for _, d in schedule.values()) + 2)
    r = {ENCODER: np.broadcast_to(cfg.kf.r_encoder, 6), IGPS: np.broadcast_to(cfg.kf.r_igps, 6)}
    rng = np.random.default_rng(seed)
    n_static = int(STATIC_S / dt)
    noise = {s: rng.normal(0.0, 1.0, (n_static, 6)) * np.sqrt(r[s]) for s in r}
    static = _Feed.start(model, schedule, history).run(n_static, lambda k, s: noise[s][k])
    deviation = float(static[n_static // 2 :].std(axis=0).max())
    # Steps from a converged filter: 5 s at rest first, so the initial covariance plays no part. The rest is
    # the same for both steps (zero readings from a zero state), so it is filtered once and then branched.
    n_warm, n_step = int(WARM_S / dt), int(STEP_S / dt)
    rest = _Feed.start(replace(model, x0=np.zeros(model.n)), schedule, history)
    rest.run(n_warm, lambda k, s: np.zeros(6))
    ones = np.ones(6)
    offset = copy.deepcopy(rest)
    both = rest.run(n_step, lambda k, s: ones)
    only_ee = offset.run(n_step, lambda k, s: ones if s == IGPS else np.zeros(6))
    return {
        "output_std_rad": deviation,
        "response_time_s": settle_time(both, dt),
        "offset_response_s": settle_time(only_ee, dt),
    }


def settle_time(y: np.ndarray, dt: float, band: float = 0.05) -> float:
    """Time after which every joint's output stays within ``band`` of the unit step (inf: never, in 10 s)."""
    outside = np.nonzero(np.abs(y - 1.0).max(axis=1) > band)[0]
    if not len(outside):
        return 0.0
    if outside[-1] == len(y) - 1:
        return math.inf
    return float((outside[-1] + 1) * dt)
