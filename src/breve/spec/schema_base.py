"""The spec's base model and number types, shared by :mod:`breve.spec.schema` and its sections."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class StrictModel(BaseModel):
    """Base: unknown keys are errors; strict types (no string-to-number or number-to-bool
    coercion; an integer is accepted where a float is expected)."""

    model_config = ConfigDict(extra="forbid", strict=True, validate_default=True, frozen=True)
