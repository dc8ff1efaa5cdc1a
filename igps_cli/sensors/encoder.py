"""Joint encoders on the motor side: they cannot see the deflection of the flexible joints."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from igps_cli.names import ENCODER
from igps_cli.sensors.base import EncoderReading, Probe, Sensor

if TYPE_CHECKING:
    from igps_cli.config import EncoderConfig, ScenarioConfig


class Encoder(Sensor):
    """Motor-side angles and velocities with noise, quantization and latency, read with the controller."""

    name = ENCODER
    with_controller = True

    def __init__(
        self, cfg: EncoderConfig, physics_hz: float, rng: np.random.Generator, every_ticks: int = 1
    ) -> None:
        super().__init__()
        self.cfg = cfg
        self.rng = rng
        self.latency_ticks = round(cfg.latency_s * physics_hz)
        #: physics ticks between readings (the encoder rate divides the control rate, checked in config)
        self.every_ticks = every_ticks

    @classmethod
    def build(
        cls, cfg: ScenarioConfig, physics_hz: int, max_ticks: int, rng: np.random.Generator, **_: object
    ) -> Encoder:
        """The scenario's encoders: a reading every ``controller.rate_hz / encoder.rate_hz`` control ticks."""
        per_control = round(physics_hz / cfg.controller.rate_hz)
        every = round(cfg.controller.rate_hz / cfg.sensors.encoder.rate_hz)
        return cls(cfg.sensors.encoder, physics_hz, rng, every_ticks=per_control * every)

    def due(self, tick: int) -> bool:
        """Every ``every_ticks`` physics ticks, from tick 0."""
        return tick % self.every_ticks == 0

    def sample(self, tick: int, probe: Probe) -> EncoderReading:
        """A reading of the motor state taken now."""
        q_m, dq_m = probe.motor_state()
        return self.read(tick, q_m, dq_m)

    def read(self, tick: int, q_motor: np.ndarray, dq_motor: np.ndarray) -> EncoderReading:
        """A reading of the given motor state taken now."""
        q = q_motor + self.rng.normal(0.0, self.cfg.noise_rad, 6)
        if self.cfg.quantization_rad > 0:
            q = np.round(q / self.cfg.quantization_rad) * self.cfg.quantization_rad
        dq = dq_motor + self.rng.normal(0.0, self.cfg.velocity_noise_rad_s, 6)
        return EncoderReading(tick, tick + self.latency_ticks, q, dq)
