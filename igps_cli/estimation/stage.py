"""The estimation stage the runner calls every control tick: sensor readings -> IK -> filter.

It is the fusion front end of thesis 3.4 and 4.2.3: every iGPS reading (already in the base frame through
the calibrated transform) is turned into joint angles by IK, delayed by the IK's own computing time, moved
from the instant it was taken to the filter step it is applied at, and given to the multi-rate, delayed
Kalman filter together with the encoder readings. Strategies read its output; they never run it.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from igps_cli.estimation.filter import Estimator, check_history
from igps_cli.estimation.models import build_filter_model, filter_model
from igps_cli.kinematics import JOINT_NAMES
from igps_cli.sensors import ENCODER, IGPS, ArrivedPose, EncoderReading, tick_ns

if TYPE_CHECKING:
    from igps_cli.config import ScenarioConfig
    from igps_cli.io.recorder import RecorderLike
    from igps_cli.kinematics import IkSolver


class EstimationStage:
    """Encoders and iGPS-IK angles fused into the arm's joint angles, once per control tick."""

    def __init__(
        self, cfg: ScenarioConfig, ik: IkSolver, physics_hz: int, ticks_per_control: int, log: RecorderLike
    ) -> None:
        self.ik = ik
        self.log = log
        self.physics_hz = physics_hz
        self.cpt = ticks_per_control
        dt_c = ticks_per_control / physics_hz
        kf, igps = cfg.kf, cfg.sensors.igps
        self.seed_from_estimate = filter_model(kf.model).link_side_output
        self.history = max(2, math.ceil(kf.history_s / dt_c))
        # Against the history actually kept (whole control ticks, at least 2), less the one tick a reading
        # can lose to the tick grid (stamped at one tick, delivered at the next): beyond that, some are lost.
        self.warnings = check_history((self.history - 1) * dt_c, {IGPS: igps.latency_s + igps.ik_delay_s})
        self.kf = Estimator(build_filter_model(kf, dt_c), history_steps=self.history)
        self.ik_delay_ticks = round(igps.ik_delay_s * physics_hz)
        self.ik_failures = 0
        self._ik_pending: list[tuple[int, int, np.ndarray]] = []  # (available tick, taken tick, q_ik)
        # The recent encoder readings, oldest first: their ticks and angles in two lists, so that bisect
        # searches plain ints (no key function per probe).
        self._enc_ticks: list[int] = []
        self._enc_qs: list[np.ndarray] = []
        self._enc_in_order = True  # whether the history's ticks never decrease
        self.estimate = np.zeros(6)  # replaced once the first encoder reading arrives
        self._started = False
        self._last_step = -1

    def _enc_at(self, tick: int) -> np.ndarray | None:
        """Encoder angles interpolated at a physics tick (readings are at control ticks)."""
        ticks, qs = self._enc_ticks, self._enc_qs
        if self._enc_in_order:
            # Ticks never decrease: bisect for the first pair around ``tick``, the one the scan finds.
            i = bisect.bisect_left(ticks, tick) - 1
            if i < 0:
                i = 0
            if i + 1 >= len(ticks) or not ticks[i] <= tick <= ticks[i + 1]:
                return None
        else:
            for i in range(len(ticks) - 1):
                if ticks[i] <= tick <= ticks[i + 1]:
                    break
            else:
                return None
        t0, t1, q0 = ticks[i], ticks[i + 1], qs[i]
        return q0 + (qs[i + 1] - q0) * ((tick - t0) / max(t1 - t0, 1))

    def _start(self, enc: EncoderReading) -> None:
        """Start the filter at the first encoder reading (the arm is at rest, the offset unknown)."""
        x0 = np.concatenate([enc.q, np.zeros(self.kf.model.n - 6)])
        self.kf = Estimator(replace(self.kf.model, x0=x0), history_steps=self.history)
        self._encoder_i, self._igps_i = self.kf.index(ENCODER), self.kf.index(IGPS)
        self._started = True

    def update(self, k: int, enc: EncoderReading, arrived: list[ArrivedPose]) -> np.ndarray:
        """Advance the filter to this control tick with the readings available now; the fused angles."""
        cpt = self.cpt
        step = k // cpt
        if not self._started:
            self._start(enc)
        if step == self._last_step:
            return self.estimate
        self._last_step = step
        kf = self.kf
        kf.advance(step)
        ticks, qs = self._enc_ticks, self._enc_qs
        if ticks and enc.taken_tick < ticks[-1]:
            self._enc_in_order = False  # a reading overtaken by an older one: _enc_at scans from then on
        ticks.append(enc.taken_tick)
        qs.append(enc.q)
        drop = len(ticks) - self.history - 2
        if drop > 0:
            del ticks[:drop], qs[:drop]
        # The encoder's own readings (finite float64 (6,), never changed after): no check or copy needed.
        kf.add_own(self._encoder_i, enc.taken_tick // cpt, enc.q)
        for r in arrived:
            seed = self._enc_at(r.stamp_tick)
            seed = enc.q if seed is None else seed
            q_ik = (
                None
                if r.ik_fails
                else self.ik.solve(r.T_base, self.estimate if self.seed_from_estimate else seed)
            )
            self.log.joint_state(
                "/igps/joints",
                tick_ns(r.stamp_tick, self.physics_hz),  # the stamp the filter is told
                tick_ns(r.arrival_tick + self.ik_delay_ticks, self.physics_hz),
                JOINT_NAMES,
                q_ik if q_ik is not None else np.full(6, np.nan),
            )
            if q_ik is None:
                self.ik_failures += 1
                continue
            jump = float(np.abs(q_ik - seed).max())
            if jump != jump:  # NaN (max propagates it): what Estimator.add refuses
                raise ValueError(f"z of sensor {IGPS!r} contains non-finite values")
            if jump > 0.2:
                self.ik_failures += 1
                continue
            self._ik_pending.append((r.arrival_tick + self.ik_delay_ticks, r.stamp_tick, q_ik))
        if self._ik_pending:
            ready = [p for p in self._ik_pending if p[0] <= k]
            if ready:
                self._ik_pending = [p for p in self._ik_pending if p[0] > k]
            for _, stamp, q_ik in ready:
                j = round(stamp / cpt)
                # Move the reading from the instant it was taken to the filter step it is applied at, by the
                # encoders' motion in between (the two clocks do not coincide; at 0.3 rad/s 4 ms is 1 mrad).
                qa, qb = self._enc_at(stamp), self._enc_at(j * cpt)
                z = q_ik + (qb - qa) if qa is not None and qb is not None else q_ik
                # Finite (q_ik was checked above, the encoder angles are) and the stage's own array.
                kf.add_own(self._igps_i, min(j, step), z)
        x = kf.output_mean()
        self.estimate = x
        ns = tick_ns(k, self.physics_hz)
        self.log.joint_state("/joint_states/estimate", ns, ns, JOINT_NAMES, x)
        return x

    def counts(self) -> dict[str, int]:
        """Counters for summary.json: IK failures and the filter's per-sensor reading statuses."""
        out = {"ik_failures": self.ik_failures}
        for sensor, c in self.kf.counts.items():
            for status, v in c.items():
                out[f"kf_{sensor}_{status}"] = v
        return out
