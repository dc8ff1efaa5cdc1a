"""Sensor models: motor-side encoders and the external tool-pose sensor (iGPS or a camera).

Every reading carries the physics tick it was taken at and the tick it becomes available to the
controller (latency), so delays are explicit and integer. Noise comes from the sensor's own seeded
generator: changing one sensor's settings never reshuffles another's noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from igps_cli.config import EncoderConfig, IgpsConfig
from igps_cli.kinematics import matrix_from_rotvec, rot_rpy, transform


@dataclass(frozen=True)
class EncoderReading:
    """Motor-side joint angles (rad) and velocities (rad/s)."""

    taken_tick: int
    arrival_tick: int
    q: np.ndarray
    dq: np.ndarray


@dataclass(frozen=True)
class PoseReading:
    """A tool pose measured in the sensor's own world frame (4x4)."""

    taken_tick: int
    arrival_tick: int
    T_sensor: np.ndarray
    #: a simulated IK failure is due on this reading (faults.ik_failure_rate)
    ik_fails: bool = False


def tick_ns(tick: int, physics_hz: int) -> int:
    """The time of a physics tick in integer nanoseconds (the log's clock; never accumulated floats)."""
    return tick * 1_000_000_000 // physics_hz


def schedule(rate_hz: float, physics_hz: float, n_ticks: int) -> np.ndarray:
    """Physics ticks at which a sensor of ``rate_hz`` takes a reading: ceil(n * physics_hz / rate_hz).

    Exact rational arithmetic: a 30 Hz sensor on a 1 kHz clock alternates 33/34-tick gaps, never drifts.
    """
    ratio = Fraction(physics_hz).limit_denominator(10**6) / Fraction(rate_hz).limit_denominator(10**6)
    n = int(n_ticks / ratio) + 2
    ticks = np.array([math.ceil(i * ratio) for i in range(n)], dtype=np.int64)
    return ticks[ticks < n_ticks]


class Encoder:
    """Joint encoders on the motor side: they cannot see the deflection of the flexible joints."""

    def __init__(self, cfg: EncoderConfig, physics_hz: float, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.latency_ticks = round(cfg.latency_s * physics_hz)

    def read(self, tick: int, q_motor: np.ndarray, dq_motor: np.ndarray) -> EncoderReading:
        """A reading of the motor state taken now."""
        q = q_motor + self.rng.normal(0.0, self.cfg.noise_rad, 6)
        if self.cfg.quantization_rad > 0:
            q = np.round(q / self.cfg.quantization_rad) * self.cfg.quantization_rad
        dq = dq_motor + self.rng.normal(0.0, self.cfg.velocity_noise_rad_s, 6)
        return EncoderReading(tick, tick + self.latency_ticks, q, dq)


class PoseTracker:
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
        self.cfg = cfg
        self.rng = rng
        self.fault_rng = fault_rng if fault_rng is not None else np.random.default_rng(0)
        self.counts = {"outliers": 0, "stuck": 0, "ik_failures_injected": 0}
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
        self._sigma_p = cfg.position_noise_mm * 1e-3 / math.sqrt(3.0)
        self._sigma_r = math.radians(cfg.orientation_noise_deg) / math.sqrt(3.0)
        self._last: tuple[int, np.ndarray] | None = None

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
            self.counts["outliers"] += 1
        t = tick / self.physics_hz
        if self._last_reading is not None and any(w.start_s <= t < w.end_s for w in f.stuck):
            noisy = self._last_reading.copy()
            self.counts["stuck"] += 1
        else:
            self._last_reading = noisy.copy()
        self.counts["ik_failures_injected"] += int(ik_fails)
        arrival = tick + self.latency_ticks + round(extra * self.physics_hz)
        return PoseReading(tick, arrival, noisy, ik_fails)

    def to_base(self, reading: PoseReading) -> np.ndarray:
        """The reading in the robot base frame, through the calibrated transform (Eq. 4.2 of the thesis)."""
        return self.T_base_sensor_calibrated @ reading.T_sensor
