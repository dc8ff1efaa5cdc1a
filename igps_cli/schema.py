"""Building blocks of every validated input model (scenario sections, strategy options, kf-test files).

Kept apart from ``config.py`` so that strategy and filter-model files can declare their own options
without importing the scenario (which imports them): the imports stay one-way.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

N_JOINTS = 6

Finite = Annotated[float, Field(allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
Joints = Annotated[list[Finite], Field(min_length=N_JOINTS, max_length=N_JOINTS)]
JointsNonNeg = Annotated[list[NonNeg], Field(min_length=N_JOINTS, max_length=N_JOINTS)]
JointsPositive = Annotated[list[Positive], Field(min_length=N_JOINTS, max_length=N_JOINTS)]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]


class InputModel(BaseModel):
    """Forbids unknown keys (a YAML typo must not vanish) and is frozen (variants are re-validated)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
