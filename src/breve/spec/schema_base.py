"""The spec's base model and number types, shared by :mod:`breve.spec.schema` and its sections."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Vec3 = Annotated[list[FiniteFloat], Field(min_length=3, max_length=3)]


def nonzero_vector(v: list[float], what: str) -> list[float]:
    """``v`` unchanged, or ValueError when it is the zero vector (a direction or an axis)."""
    if not math.sqrt(sum(x * x for x in v)) > 0:
        raise ValueError(f"{what} must be a non-zero vector, got {v}")
    return v


class StrictModel(BaseModel):
    """Base: unknown keys are errors; strict types (no string-to-number or number-to-bool
    coercion; an integer is accepted where a float is expected)."""

    model_config = ConfigDict(extra="forbid", strict=True, validate_default=True, frozen=True)
