"""Sensor models, one file each, and the one registry that names them.

A sensor's name is its scenario key (``sensors.<name>``), its name in the Kalman filter and the prefix of
its counters in summary.json. To add one: a ``Sensor`` subclass in its own file, its config section in
``config.SensorsConfig``, and its line in :data:`SENSOR_TYPES`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from igps_cli.sensors.base import (
    ArrivedPose,
    EncoderReading,
    PoseReading,
    Probe,
    Sensor,
    schedule,
    tick_ns,
)
from igps_cli.sensors.encoder import Encoder
from igps_cli.sensors.pose_tracker import PoseTracker

if TYPE_CHECKING:
    from igps_cli.config import ScenarioConfig

from igps_cli.names import ENCODER, IGPS  # noqa: E402

#: every sensor of a run, in the order they are read and counted
SENSOR_TYPES: dict[str, type[Sensor]] = {ENCODER: Encoder, IGPS: PoseTracker}

__all__ = [
    "ENCODER",
    "IGPS",
    "SENSOR_TYPES",
    "ArrivedPose",
    "Encoder",
    "EncoderReading",
    "PoseReading",
    "PoseTracker",
    "Probe",
    "Sensor",
    "make_sensors",
    "schedule",
    "tick_ns",
]


def make_sensors(
    cfg: ScenarioConfig,
    physics_hz: int,
    max_ticks: int,
    rngs: dict[str, np.random.Generator],
    fault_rng: np.random.Generator,
    calibration_rng: np.random.Generator,
) -> dict[str, Sensor]:
    """Every sensor of the scenario, each with its own noise generator (``rngs[name]``).

    Faults and the set-up's calibration errors come from generators of their own, so changing a fault
    rate or a calibration sigma never reshuffles the noise.
    """
    return {
        name: kind.build(
            cfg, physics_hz, max_ticks, rngs[name], fault_rng=fault_rng, calibration_rng=calibration_rng
        )
        for name, kind in SENSOR_TYPES.items()
    }
