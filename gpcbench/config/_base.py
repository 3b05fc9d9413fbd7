"""Shared pieces of the config models: the frozen base class, number types, limits.

Every model is frozen and forbids unknown keys, so a misspelt key is an error rather than a
silently ignored setting; every field's docstring is its help text (``gpcbench schema``).
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field

__all__ = [
    "MAX_PREDICTION_HORIZON", "MAX_STEPS", "FiniteFloat", "NonNegFloat", "PositiveFloat", "Vec3", "Vec4",
]

#: Largest prediction horizon accepted; G alone is (3N x 4N) doubles and the
#: step cost grows as N^3, so N = 500 already takes seconds per sample.
MAX_PREDICTION_HORIZON = 500
#: Largest number of simulated samples (a 2-hour run at 50 Hz).
MAX_STEPS = 360_000


class _Model(BaseModel):
    """Frozen, closed (``extra='forbid'``) model whose field docstrings are the help text."""

    model_config = ConfigDict(
        frozen=True, extra="forbid", use_attribute_docstrings=True, validate_default=True
    )



Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]


def _not_bool(value: Any) -> Any:
    # YAML `true` would otherwise pass as 1.0: a switch where a number belongs is a mistake.
    if isinstance(value, bool):
        raise ValueError(f"expected a number, got {str(value).lower()}")
    return value


PositiveFloat = Annotated[float, BeforeValidator(_not_bool), Field(gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, BeforeValidator(_not_bool), Field(ge=0, allow_inf_nan=False)]
FiniteFloat = Annotated[float, BeforeValidator(_not_bool), Field(allow_inf_nan=False)]


#: Before-validator refusing booleans; physical parameters also get [lo, hi] ranges so that absurd
#: values (1e-300 m screw leads, 1e300 kg payloads) are refused here instead of overflowing in the
#: numerics.
_NB = BeforeValidator(_not_bool)
