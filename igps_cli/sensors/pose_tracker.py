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
from igps_cli.names import IGPS
from igps_cli.sensors.base import ArrivedPose, PoseReading, Probe, Sensor, schedule

if TYPE_CHECKING:
    from igps_cli.config import IgpsConfig, ScenarioConfig

_EYE4 = np.eye(4)
_EYE4.setflags(write=False)


class PoseTracker(Sensor):
    """The iGPS: the true tool pose seen from its own world frame, with its whole measurement chain.

    Per reading: the believed probe -> tool0 offset's error (tool frame), a systematic lag of a moving
    probe, white noise, outliers and stuck readings, a latency to arrival (plus jitter), dropouts. The
    controller maps a reading to the base frame through its calibrated transform, whose error rotates
    about ``calibration_pivot``; the stamp it is told is the sampling or the arrival time.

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
        calibration_rng: np.random.Generator | None = None,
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
        # The set-up's errors, drawn once per seed (their own generator: noise and faults stay the same).
        cal_rng = calibration_rng if calibration_rng is not None else np.random.default_rng(0)
        cal_mm = np.array(cfg.calibration_error_mm) + cal_rng.normal(0.0, cfg.calibration_sigma_mm, 3)
        cal_deg = np.array(cfg.calibration_error_deg) + cal_rng.normal(0.0, cfg.calibration_sigma_deg, 3)
        tool_mm = np.array(cfg.tool_offset_error_mm) + cal_rng.normal(0.0, cfg.tool_offset_sigma_mm, 3)
        tool_deg = np.array(cfg.tool_offset_error_deg) + cal_rng.normal(0.0, cfg.tool_offset_sigma_deg, 3)
        #: what the controller believes the sensor frame is: a base-frame error E, rotating about the pivot
        #: (the robot base, or the sensor frame's origin with its lever arm), applied to the true transform
        pivot = np.zeros(3) if cfg.calibration_pivot == "robot_base" else self.T_base_sensor[:3, 3]
        R_e = rot_rpy(*np.radians(cal_deg))
        E = transform(R_e, cal_mm * 1e-3 + pivot - R_e @ pivot)
        self.T_base_sensor_calibrated = np.linalg.inv(E) @ self.T_base_sensor
        #: the error of the believed probe -> tool0 offset: the sensor reports tool0 at T_tool @ this
        self.T_tool_error = transform(rot_rpy(*np.radians(tool_deg)), tool_mm * 1e-3)
        self.lag_s = cfg.dynamic_lag_s
        self.stamp_offset_ticks = round(cfg.time_sync_error_s * physics_hz)
        self.ticks = [int(t) for t in schedule(cfg.rate_hz, physics_hz, n_ticks)]
        self._tick_set = set(self.ticks)
        self._last_delivered: np.ndarray | None = None
        self.repeats_rejected = 0
        self._sigma_p = cfg.position_noise_mm * 1e-3 / math.sqrt(3.0)
        self._sigma_r = math.radians(cfg.orientation_noise_deg) / math.sqrt(3.0)
        self._speed_noise = cfg.speed_noise_mm_per_m_s
        self._noisy = cfg.position_noise_mm > 0 or cfg.orientation_noise_deg > 0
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
        calibration_rng: np.random.Generator | None = None,
    ) -> PoseTracker:
        """The scenario's iGPS (``sensors.igps``), scheduled over the whole allowed duration."""
        return cls(cfg.sensors.igps, physics_hz, max_ticks, rng, fault_rng, calibration_rng)

    def due(self, tick: int) -> bool:
        """At the ticks of its own rate (exact integer schedule)."""
        return tick in self._tick_set

    def sample(self, tick: int, probe: Probe) -> PoseReading | None:
        """A reading of the true tool pose taken now, or None during a dropout."""
        return self.read(tick, probe.tool_pose())

    def deliver(self, tick: int) -> list[PoseReading]:
        """Arrived readings, less bit-identical repeats.

        A real sensor's noise never repeats a reading to the last bit: a repeat is a frozen sensor (or
        measurement server), and the receiver drops it. A noiseless sensor (an error budget switches the
        noise off) repeats itself whenever the arm is still, which is no fault.
        """
        arrived = super().deliver(tick)
        if not arrived:
            return arrived
        fresh = []
        for r in arrived:
            last = self._last_delivered
            # (a == b).all(): np.array_equal on two 4x4 arrays, without its wrapper
            if self._noisy and last is not None and bool((r.T_sensor == last).all()):
                self.repeats_rejected += 1
                continue
            self._last_delivered = r.T_sensor
            fresh.append(r)
        return fresh

    def stamp_tick(self, reading: PoseReading) -> int:
        """The tick the controller is told the reading was taken at (sampling or arrival, + sync error)."""
        base = reading.taken_tick if self.cfg.stamp == "sampled" else reading.arrival_tick
        return base + self.stamp_offset_ticks

    def arrived_pose(self, reading: PoseReading) -> ArrivedPose:
        """The reading as the controller has it: its stamp and the base-frame pose (calibrated transform)."""
        return ArrivedPose(
            self.stamp_tick(reading), reading.arrival_tick, self.to_base(reading), reading.ik_fails
        )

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
        p = T_base_tool[:3, 3]
        if self._last is not None and tick > self._last[0]:
            # of the tool, m/s, from the previous reading's instant
            velocity = (p - self._last[1]) * (self.physics_hz / (tick - self._last[0]))
        else:
            velocity = np.zeros(3)
        self._last = (tick, p.copy())
        sigma_p = self._sigma_p
        if self._speed_noise:  # 0 * speed adds an exact 0: the norm only matters with this noise
            sigma_p = sigma_p + self._speed_noise * 1e-3 * float(np.linalg.norm(velocity)) / math.sqrt(3.0)
        # Draw the noise even when the reading is lost, so a dropout does not shift later noise samples.
        dp = self.rng.normal(0.0, 1.0, 3) * sigma_p
        dr = self.rng.normal(0.0, self._sigma_r, 3)
        f = self.cfg.faults
        # Fault draws come from their own generator, every reading, so faults never shift the noise.
        fault_rng = self.fault_rng
        spike = fault_rng.random() < f.outlier_rate
        direction = fault_rng.normal(0.0, 1.0, 3)
        extra = abs(fault_rng.normal(0.0, f.jitter_s)) if f.jitter_s > 0 else 0.0
        ik_fails = fault_rng.random() < f.ik_failure_rate
        if self.windows and self.in_dropout(tick):
            return None
        # What the probes report as tool0: offset by the error of the believed probe -> tool0 transform,
        # and, moving, where it was dynamic_lag_s earlier (Wang et al.'s systematic tracking error).
        T_seen = T_base_tool @ self.T_tool_error
        if self.lag_s > 0.0:
            T_seen[:3, 3] -= velocity * self.lag_s
        T = self.T_sensor_base @ T_seen
        noisy = _EYE4.copy()
        noisy[:3, :3] = matrix_from_rotvec(dr) @ T[:3, :3]
        noisy[:3, 3] = T[:3, 3] + dp
        if spike:
            noisy[:3, 3] += direction / np.linalg.norm(direction) * f.outlier_mm * 1e-3
            self.fault_counts["outliers"] += 1
        if f.stuck:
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
