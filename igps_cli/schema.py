"""Building blocks of every validated input model (scenario sections, strategy options, kf-test files).

Kept apart from ``config.py`` so that strategy and filter-model files can declare their own options
without importing the scenario (which imports them): the imports stay one-way.
"""

from __future__ import annotations

import functools
import types
import typing
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator

N_JOINTS = 6

Finite = Annotated[float, Field(allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]


class InputModel(BaseModel):
    """Forbids unknown keys (a YAML typo must not vanish) and is frozen (variants are re-validated)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_for_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        """``true`` is not a number: pydantic would read it as 1 (``--set seed=true`` ran seed 1)."""
        if _holds_bool(value) and info.field_name is not None:
            field = cls.model_fields.get(info.field_name)
            if field is not None and not _accepts_bool(field.annotation):
                raise ValueError("expected a number, not a boolean (true/false)")
        return value


def _holds_bool(value: Any) -> bool:
    """A bool, or a list (of lists) holding one; mappings are nested models, checked by their own fields."""
    if isinstance(value, bool):
        return True
    return isinstance(value, list | tuple) and any(_holds_bool(v) for v in value)


def _accepts_bool(annotation: Any) -> bool:
    """Whether a field's type takes a bool anywhere (``simplify: bool``, ``Any``), so true/false is meant."""
    try:
        return _accepts_bool_cached(annotation)
    except TypeError:  # an unhashable annotation: not worth caching
        return _accepts_bool_cached.__wrapped__(annotation)


@functools.cache
def _accepts_bool_cached(annotation: Any) -> bool:
    if annotation is bool or annotation is Any:
        return True
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is not None:
        return any(_accepts_bool(a) for a in typing.get_args(annotation) if not isinstance(a, str | int))
    return False
