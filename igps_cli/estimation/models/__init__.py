"""The filter-model registry, keyed by the string the scenario's ``kf.model`` takes.

To add a model: a file here with its factory and a ``SPEC``, and its line in :data:`FILTER_MODELS`. A
parameter no model has read before also needs its field in ``config.KfConfig`` (validated there).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from igps_cli.errors import ConfigError
from igps_cli.estimation.models import bias, bias_rate, constant_velocity, thesis
from igps_cli.estimation.models.spec import FilterModelSpec

if TYPE_CHECKING:
    import numpy as np

    from igps_cli.estimation.kf_model import KFModel

FILTER_MODELS: dict[str, FilterModelSpec] = {
    m.SPEC.name: m.SPEC for m in (thesis, constant_velocity, bias, bias_rate)
}

__all__ = ["FILTER_MODELS", "FilterModelSpec", "build_filter_model", "filter_model"]


def filter_model(name: str) -> FilterModelSpec:
    """The registered model ``name``; ConfigError naming the known ones otherwise."""
    try:
        return FILTER_MODELS[name]
    except KeyError:
        raise ConfigError(
            f"unknown Kalman-filter model '{name}' (choose from {', '.join(FILTER_MODELS)})"
        ) from None


def build_filter_model(kf, dt_s: float, x0: np.ndarray | None = None) -> KFModel:
    """The scenario's Kalman-filter model (its ``kf`` section), joint state starting at ``x0`` (zeros).

    Raises:
        ConfigError: an unknown model, or a covariance that is not positive semi-definite or of the
            wrong size.
    """
    import numpy as np

    spec = filter_model(kf.model)
    q0 = np.zeros(6) if x0 is None else np.asarray(x0, dtype=float)
    try:
        return spec.build(kf, dt_s, q0)
    except ValueError as e:
        raise ConfigError(f"kf: {e}") from None
