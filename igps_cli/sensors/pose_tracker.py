"""The external tool-pose sensor: iGPS by default, a camera with ``preset: kinect``.

It sees the true tool pose from its own world frame, with noise, speed-dependent noise, latency, dropouts
and faults; the controller turns a reading into the base frame through the *calibrated* transform, which
may differ from the true one (``calibration_error_mm/deg``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from igps_cli.kinematics import matrix_from_rotvec, rot_rpy, transform
from igps_cli.sensors.base import ArrivedPose, PoseReading, Probe, Sensor, schedule
from igps_cli.sensors.names import IGPS

if TYPE_CHECKING:
    from igps_cli.config import IgpsConfig, ScenarioConfig


class PoseTracker(Sensor):
    """The iGPS: the true tool pose seen from its own world frame, with noise, latency and dropouts.

    ``position_noise_mm`` is the RMS of the 3-D position error (as the thesis's 0.2 mm static figure), so
    each axis gets sigma = position_noise_mm / sqrt(3); likewise for the orientation noise.
    """

    def __init__(
        self,
        cfg: IgpsConfig,
        physics_hz: float,
        n_ticks: int,
        rng: np.random.Generator,
        fault_rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__()
        self.cfg = cfg
        self.rng = rng
        self.fault_rng = fault_rng if fault_rng is not None else np.random.default_rng(0)
        self.fault_counts = {"outliers": 0, "stuck": 0, "ik_failures_injected": 0}
        # Random dropouts: a Poisson process of losses, drawn once from the fault generator.
        self.windows = [(d.start_s, d.end_s) for d in cfg.dropouts]
        if cfg.dropout_rate_hz > 0:
            t, horizon = 0.0, n_ticks / physics_hz
            while True:
                t += self.fault_rng.exponential(1.0 / cfg.dropout_rate_hz)
                if t >= horizon:
                    break
                self.windows.append((t, t + cfg.dropout_duration_s))
        self._last_reading: np.ndarray | None = None
        self.physics_hz = physics_hz
        self.latency_ticks = round(cfg.latency_s * physics_hz)
        #: true pose of the iGPS world frame in the robot base frame
        self.T_base_sensor = transform(
            rot_rpy(*np.radians(cfg.frame_rpy_deg)), np.array(cfg.frame_position_m)
        )
        self.T_sensor_base = np.linalg.inv(self.T_base_sensor)
        #: what the controller believes that transform is (calibration error included)
        cal = transform(
            rot_rpy(*np.radians(cfg.calibration_error_deg)), np.array(cfg.calibration_error_mm) * 1e-3
        )
        self.T_base_sensor_calibrated = self.T_base_sensor @ cal
        self.ticks = [int(t) for t in schedule(cfg.rate_hz, physics_hz, n_ticks)]
        self._tick_set = set(self.ticks)
        self._last_delivered: np.ndarray | None = None
        self.repeats_rejected = 0
        self._sigma_p = cfg.position_noise_mm * 1e-3 / math.sqrt(3.0)
        self._sigma_r = math.radians(cfg.orientation_noise_deg) / math.sqrt(3.0)
        self._last: tuple[int, np.ndarray] | None = None

    name = IGPS

    @classmethod
    def build(
        cls,
        cfg: ScenarioConfig,
        physics_hz: int,
        max_ticks: int,
        rng: np.random.Generator,
        *,
        fault_rng: np.random.Generator | None = None,
    ) -> PoseTracker:
        """The scenario's iGPS (``sensors.igps``), scheduled over the whole allowed duration."""
        return cls(cfg.sensors.igps, physics_hz, max_ticks, rng, fault_rng)

    def due(self, tick: int) -> bool:
        """At the ticks of its own rate (exact integer schedule)."""
        return tick in self._tick_set

    def sample(self, tick: int, probe: Probe) -> PoseReading | None:
        """A reading of the true tool pose taken now, or None during a dropout."""
        return self.read(tick, probe.tool_pose())

    def deliver(self, tick: int) -> list[PoseReading]:
        """Arrived readings, less bit-identical repeats.

        A real sensor's noise never repeats a reading to the last bit: a repeat is a frozen sensor (or
        measurement server), and the receiver drops it.
        """
        fresh = []
        for r in super().deliver(tick):
            if self._last_delivered is not None and np.array_equal(r.T_sensor, self._last_delivered):
                self.repeats_rejected += 1
                continue
            self._last_delivered = r.T_sensor
            fresh.append(r)
        return fresh

    def arrived_pose(self, reading: PoseReading) -> ArrivedPose:
        """The reading as the controller has it: stamps and the base-frame pose (calibrated transform)."""
        return ArrivedPose(reading.taken_tick, reading.arrival_tick, self.to_base(reading), reading.ik_fails)

    def counts(self) -> dict[str, int]:
        """Counters for summary.json: readings, dropouts, in flight at the end, rejected, faults."""
        return {
            "igps_readings": self.taken,
            "igps_dropped": self.lost,
            "igps_in_flight_at_end": len(self.in_flight),
            "igps_repeats_rejected": self.repeats_rejected,
            **{f"igps_{k}": v for k, v in self.fault_counts.items()},
        }

    def in_dropout(self, tick: int) -> bool:
        """Whether line of sight is lost at this tick."""
        t = tick / self.physics_hz
        return any(a <= t < b for a, b in self.windows)

    def read(self, tick: int, T_base_tool: np.ndarray) -> PoseReading | None:
        """A reading of the true tool pose taken now, or None during a dropout."""
        speed = 0.0
        if self._last is not None and tick > self._last[0]:
            speed = (
                float(np.linalg.norm(T_base_tool[:3, 3] - self._last[1]))
                * self.physics_hz
                / (tick - self._last[0])
            )
        self._last = (tick, T_base_tool[:3, 3].copy())
        sigma_p = self._sigma_p + self.cfg.speed_noise_mm_per_m_s * 1e-3 * speed / math.sqrt(3.0)
        # Draw the noise even when the reading is lost, so a dropout does not shift later noise samples.
        dp = self.rng.normal(0.0, 1.0, 3) * sigma_p
        dr = self.rng.normal(0.0, self._sigma_r, 3)
        f = self.cfg.faults
        # Fault draws come from their own generator, every reading, so faults never shift the noise.
        spike = self.fault_rng.random() < f.outlier_rate
        direction = self.fault_rng.normal(0.0, 1.0, 3)
        extra = abs(self.fault_rng.normal(0.0, f.jitter_s)) if f.jitter_s > 0 else 0.0
        ik_fails = self.fault_rng.random() < f.ik_failure_rate
        if self.in_dropout(tick):
            return None
        T = self.T_sensor_base @ T_base_tool
        noisy = np.eye(4)
        noisy[:3, :3] = matrix_from_rotvec(dr) @ T[:3, :3]
        noisy[:3, 3] = T[:3, 3] + dp
        if spike:
            noisy[:3, 3] += direction / np.linalg.norm(direction) * f.outlier_mm * 1e-3
            self.fault_counts["outliers"] += 1
        t = tick / self.physics_hz
        if self._last_reading is not None and any(w.start_s <= t < w.end_s for w in f.stuck):
            noisy = self._last_reading.copy()
            self.fault_counts["stuck"] += 1
        else:
            self._last_reading = noisy.copy()
        self.fault_counts["ik_failures_injected"] += int(ik_fails)
        arrival = tick + self.latency_ticks + round(extra * self.physics_hz)
        return PoseReading(tick, arrival, noisy, ik_fails)

    def to_base(self, reading: PoseReading) -> np.ndarray:
        """The reading in the robot base frame, through the calibrated transform (Eq. 4.2 of the thesis)."""
        return self.T_base_sensor_calibrated @ reading.T_sensor
