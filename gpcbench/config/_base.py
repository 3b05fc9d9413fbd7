"""Shared pieces of the config models: the frozen base class, number types, limits.

Every model is frozen and forbids unknown keys, so a misspelt key is an error rather than a
silently ignored setting; every field's docstring is its help text (``gpcbench schema``).
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field

__all__ = [
    "MAX_MAGNITUDE", "MAX_PLAN_HORIZON", "MAX_PREDICTION_BYTES", "MAX_PREDICTION_HORIZON", "MAX_STEPS",
    "MAX_TEXT_LENGTH",
    "MAX_TOTAL_TIME", "FiniteFloat", "NonNegFloat", "NonNegSeconds", "PositiveFloat", "Seconds", "Vec3", "Vec4",
]

#: Largest prediction horizon of the controller; without the compiled Riccati kernel its dense
#: solve holds G, (3N x 4N) doubles (24 MB at N = 500), and costs O(N^3) a step.
MAX_PREDICTION_HORIZON = 500
#: Largest plan (plan.max_horizon, or plan.duration / sample_time) [samples]. A solve costs O(N)
#: time and memory (planning/window.py), a plan of N solves O(N^2) time: about 0.3 s at N = 200,
#: 2 s at 500, 4 s at 1000 and 13 s at 2000 on the 2-core machine of the benchmarks, < 100 MB.
#: Drive-force limits add dense rows, O(N^2) memory, checked against MAX_PREDICTION_BYTES.
MAX_PLAN_HORIZON = 2000
#: Largest number of simulated samples, the settle phase included (a 2-hour run at 50 Hz).
MAX_STEPS = 360_000
#: Longest simulated time [s] (the settle phase included), and the cap of every time field.
MAX_TOTAL_TIME = 7200.0
#: Largest memory of the prediction matrices of one horizon [bytes]: the controller's G (3N x n_u N
#: doubles; with N <= 500 and 4 drives 24 MB, so the cap holds for every accepted horizon) and a
#: plan's drive-limit rows (planning.constraints.drive_row_bytes: refused above the cap, i.e.
#: N > 288, or N > 192 with a rate limit).
MAX_PREDICTION_BYTES = 64_000_000
#: Largest magnitude of any other real-valued field (weights, offsets, limits); SI units.
MAX_MAGNITUDE = 1e12
#: Longest free-text field (``description``) [characters].
MAX_TEXT_LENGTH = 10_000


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


PositiveFloat = Annotated[float, BeforeValidator(_not_bool), Field(gt=0, le=MAX_MAGNITUDE, allow_inf_nan=False)]
NonNegFloat = Annotated[float, BeforeValidator(_not_bool), Field(ge=0, le=MAX_MAGNITUDE, allow_inf_nan=False)]
FiniteFloat = Annotated[
    float, BeforeValidator(_not_bool), Field(ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE, allow_inf_nan=False)
]
#: A time span [s]: at least 1 µs, at most :data:`MAX_TOTAL_TIME`.
Seconds = Annotated[float, BeforeValidator(_not_bool), Field(ge=1e-6, le=MAX_TOTAL_TIME, allow_inf_nan=False)]
#: A time span [s] that may be 0, at most :data:`MAX_TOTAL_TIME`.
NonNegSeconds = Annotated[float, BeforeValidator(_not_bool), Field(ge=0, le=MAX_TOTAL_TIME, allow_inf_nan=False)]


#: Before-validator refusing booleans; physical parameters also get [lo, hi] ranges so that absurd
#: values (1e-300 m screw leads, 1e300 kg payloads) are refused here instead of overflowing in the
#: numerics.
_NB = BeforeValidator(_not_bool)
