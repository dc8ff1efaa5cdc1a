"""What a filter model registers: how to build it from the scenario's ``kf`` section, and what it reads."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from igps_cli.config import KfConfig
    from igps_cli.estimation.kf_model import KFModel


@dataclass(frozen=True)
class FilterModelSpec:
    """One Kalman-filter model, keyed by the string ``kf.model`` takes.

    Attributes:
        name: the config string.
        build: (kf section, filter step in s, initial joint angles (6,)) -> the validated model.
        params: the ``kf`` keys the model reads; ``tune-kf`` sweeps only these for it.
        link_side_output: its output follows the link side (not the encoders), so the IK of an iGPS
            reading is seeded from the previous estimate rather than from the encoder angles.
    """

    name: str
    build: Callable[[KfConfig, float, np.ndarray], KFModel]
    params: tuple[str, ...]
    link_side_output: bool
