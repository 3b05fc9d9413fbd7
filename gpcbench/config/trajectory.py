"""Config sections ``trajectory`` (a discriminated union on ``type``) and ``plan``.

Units are SI throughout; poses are [x, z, psi] in [m, m, rad].
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BeforeValidator, Field, model_validator

from gpcbench._files import MAX_CSV_BYTES, read_text_bounded
from gpcbench.config._base import (
    MAX_PLAN_HORIZON,
    MAX_TOTAL_TIME,
    FiniteFloat,
    NonNegFloat,
    NonNegSeconds,
    PositiveFloat,
    Seconds,
    Vec3,
    _Model,
    _not_bool,
)
from gpcbench.planning.obstacles import HUB_EDGE

__all__ = [
    "BoxObstacleConfig", "CircleConfig", "CircleObstacleConfig", "ObstacleConfig", "FileTrajectoryConfig",
    "LineConfig", "PlanConfig", "PlannedTrajectoryConfig", "PointConfig",
    "SCurveConfig", "TrajectoryConfig",
]


# --------------------------------------------------------------------------- trajectory
class _TrajectoryBase(_Model):
    hold: NonNegSeconds = 2.0
    """Time the reference holds its end pose after the motion [s] (judges the steady state)."""


class SCurveConfig(_TrajectoryBase):
    """The paper's S test (plant.md §9.7): an S in the x-z plane with a rotation profile."""

    type: Literal["s-curve"] = "s-curve"
    """Trajectory type."""
    duration: Seconds = 4.0
    """Duration of the motion [s]; quintic time scaling."""
    amplitude: NonNegFloat = 0.08
    """Half-width of the S in x [m]: x = x_center + amplitude sin(pi (s - 1/2))."""
    x_center: FiniteFloat = 0.0
    """Centre of the S in x [m]."""
    z_start: FiniteFloat = -0.10
    """Start height [m]."""
    height: FiniteFloat = 0.20
    """Height travelled [m]: z = z_start + height s."""
    rotation_amplitude: FiniteFloat = 0.08726646259971647
    """Rotation amplitude [rad] (default 5 deg): psi = amplitude sin(pi s)."""


class LineConfig(_TrajectoryBase):
    """Straight line between two poses with quintic timing."""

    type: Literal["line"] = "line"
    """Trajectory type."""
    start: Vec3 = (-0.08, -0.06, 0.0)
    """Start pose [m, m, rad]."""
    end: Vec3 = (0.08, 0.06, 0.05)
    """End pose [m, m, rad]."""
    duration: Seconds = 2.0
    """Duration of the motion [s]."""


class PointConfig(_TrajectoryBase):
    """Point-to-point move from start (default home) to a target with quintic timing."""

    type: Literal["point"] = "point"
    """Trajectory type."""
    start: Vec3 = (0.0, 0.0, 0.0)
    """Start pose [m, m, rad]."""
    target: Vec3 = (0.05, 0.05, 0.05)
    """Target pose [m, m, rad]."""
    duration: Seconds = 1.5
    """Duration of the move [s]."""


class CircleConfig(_TrajectoryBase):
    """Circle in the x-z plane; the angle follows quintic timing so it starts and ends at rest."""

    type: Literal["circle"] = "circle"
    """Trajectory type."""
    center: tuple[FiniteFloat, FiniteFloat] = (0.0, 0.0)
    """Centre (x, z) [m]."""
    radius: PositiveFloat = 0.06
    """Radius [m]."""
    revolutions: PositiveFloat = 1.0
    """Number of revolutions [-]."""
    start_angle: FiniteFloat = 0.0
    """Start angle [rad] measured from +x toward +z."""
    rotation_amplitude: FiniteFloat = 0.0
    """Rotation amplitude [rad]: psi = amplitude sin(pi s)."""
    duration: Seconds = 4.0
    """Duration of the motion [s]."""


class FileTrajectoryConfig(_TrajectoryBase):
    """A reference read from a CSV (the trajectory.csv that `gpcbench plan` writes)."""

    type: Literal["file"] = "file"
    """Trajectory type."""
    path: str
    """CSV path; relative paths are resolved against the config file's folder."""


# --------------------------------------------------------------------------- planning
def _bounded(lo_open: float, hi: float):  # noqa: ANN202 - a pydantic annotation
    return Annotated[float, BeforeValidator(_not_bool), Field(gt=lo_open, le=hi, allow_inf_nan=False)]


class CircleObstacleConfig(_Model):
    """A disc in the x-z plane the platform's footprint keeps ``plan.clearance`` away from."""

    type: Literal["circle"] = "circle"
    """Obstacle type."""
    center: tuple[FiniteFloat, FiniteFloat]
    """Centre (x, z) [m]."""
    radius: PositiveFloat
    """Radius [m]."""


class BoxObstacleConfig(_Model):
    """A rectangle in the x-z plane, rotated by ``angle`` about its centre."""

    type: Literal["box"] = "box"
    """Obstacle type."""
    center: tuple[FiniteFloat, FiniteFloat]
    """Centre (x, z) [m]."""
    size: tuple[PositiveFloat, PositiveFloat]
    """Width and height (w, h) along the box's own axes [m]."""
    angle: FiniteFloat = 0.0
    """Rotation [rad], counter-clockwise from +x toward +z."""


ObstacleConfig = Annotated[CircleObstacleConfig | BoxObstacleConfig, Field(discriminator="type")]

#: Most obstacles of one plan (each adds two rows per sample to every solve).
MAX_OBSTACLES = 20


class PlanConfig(_Model):
    """Quadratically-optimal trajectory planning (paper §3.3, eqs. 31-32; gpc.md §6).

    GPC on the nominal robot model from ``start`` (at rest) to ``end`` with N = N_max and
    N_o = N - k: only the last k planned poses and every input of the horizon are weighted,
    a soft terminal constraint plus minimum input energy. With the defaults the end is
    reached at N_max within about 1e-6 mm and the progress follows 10s^3 - 15s^4 + 6s^5 (``arrival:
    smooth``) or, with ``arrival: paper``, 3s^2 - 2s^3 within 0.7 %.
    """

    start: Vec3 = (-0.08, -0.08, 0.0)
    """Start pose [m, m, rad]."""
    end: Vec3 = (0.08, 0.08, 0.087266)
    """End pose [m, m, rad]."""
    duration: Seconds | None = 2.0
    """Planned motion time [s]; sets N_max = duration / sample_time (give this or max_horizon)."""
    max_horizon: Annotated[int, Field(strict=True, ge=2)] | None = None
    """N_max [samples]: the first (longest) horizon; default duration / sample_time."""
    min_horizon: Annotated[int, Field(strict=True, ge=1)] = 12
    """N_min [samples]: the horizon stops shrinking here (paper: k < N_min < ~20)."""
    variant: Literal["absolute", "incremental"] = "absolute"
    """Model order k: absolute (k = 2, position and velocity) or incremental (k = 3)."""
    arrival: Literal["smooth", "paper"] = "smooth"
    """smooth: the absolute plan's moves are weighted so that its acceleration is zero at the start and
    into the hold (progress 10s^3 - 15s^4 + 6s^5); paper: the paper's constant lambda_u (3s^2 - 2s^3,
    whose acceleration steps into the hold). The incremental plan is the same with both."""
    shrinking: bool = True
    """Re-plan every sample with N := N_max, N_max - 1, ..., N_min (eq. 32); false = one shot on the
    model frozen at the start."""
    output_weight: NonNegFloat | tuple[NonNegFloat, NonNegFloat, NonNegFloat] = 1.0
    """lambda_y: square-root weight of the last k output differences [1/m, 1/m, 1/rad]."""
    input_weight: NonNegFloat = 1.0e-7
    """lambda_u: square-root weight of the inputs over the whole horizon [1/N] (incremental [s/N]).

    Small against lambda_y makes the terminal constraint effectively hard: with lambda_y = 1 the
    terminal miss is ~1e-6 mm at 1e-7, 1e-4 mm at 1e-6 and 0.01 mm at 1e-5 (absolute, default
    move); the incremental plan lags its quintic noticeably from 1e-6 s/N up."""
    hold: NonNegSeconds = 1.0
    """Time the planned trajectory rests at the end pose after N_max samples [s]."""
    obstacles: Annotated[tuple[ObstacleConfig, ...], Field(max_length=MAX_OBSTACLES)] = ()
    """Convex obstacles in the x-z plane: {type: circle, center: [x, z], radius} or
    {type: box, center: [x, z], size: [w, h], angle} [m, rad]."""
    clearance: Annotated[float, BeforeValidator(_not_bool), Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.005
    """Least distance between the platform's footprint and every obstacle [m], at every sample and
    between samples."""
    footprint_radius: _bounded(0.0, 1.0) | None = None  # type: ignore[valid-type]
    """Radius of the platform's footprint circle around its centre [m]; default the hub's
    half-diagonal (0.08 m hub: 0.0566 m)."""
    drive_force_max: _bounded(0.0, 1e6) | None = None  # type: ignore[valid-type]
    """|F_i| limit of the planned drive forces [N], a hard constraint of every solve (default none)."""
    drive_force_rate_max: _bounded(0.0, 1e9) | None = None  # type: ignore[valid-type]
    """|dF_i/dt| limit of the planned drive forces between samples [N/s] (default none)."""

    @property
    def footprint(self) -> float:
        """Footprint radius [m] (``footprint_radius`` or the hub's half-diagonal)."""
        return self.footprint_radius if self.footprint_radius is not None else HUB_EDGE / math.sqrt(2.0)

    @model_validator(mode="after")
    def _horizons(self) -> PlanConfig:
        if self.duration is None and self.max_horizon is None:
            raise ValueError("give plan.duration or plan.max_horizon")
        if self.max_horizon is not None and self.max_horizon > MAX_PLAN_HORIZON:
            raise ValueError(
                f"max_horizon ({self.max_horizon}) exceeds the supported maximum {MAX_PLAN_HORIZON}"
            )
        k = 2 if self.variant == "absolute" else 3
        if self.min_horizon <= k:
            raise ValueError(
                f"min_horizon ({self.min_horizon}) must exceed the model order k = {k} ({self.variant})"
            )
        return self

    def horizon(self, sample_time: float) -> int:
        """N_max for the given sample time."""
        if self.max_horizon is not None:
            return self.max_horizon
        assert self.duration is not None
        return int(round(self.duration / sample_time))


class PlannedTrajectoryConfig(_TrajectoryBase):
    """Track the trajectory planned from the config's ``plan`` section (planned when the run starts)."""

    type: Literal["planned"] = "planned"
    """Trajectory type."""


TrajectoryConfig = Annotated[
    SCurveConfig | LineConfig | PointConfig | CircleConfig | FileTrajectoryConfig | PlannedTrajectoryConfig,
    Field(discriminator="type"),
]



def _file_duration(path: str) -> float:
    """Last time stamp of a trajectory CSV [s] (only the first column is read).

    The file is read through the bounded reader (:mod:`gpcbench._files`): a FIFO, a device or a
    file over the CSV size cap is refused, never read without bound.
    """
    try:
        text = read_text_bounded(path, MAX_CSV_BYTES, "trajectory CSV")
    except ValueError as exc:
        raise ValueError(f"trajectory.path: {exc}") from None
    lines = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    if not lines or not lines[0].strip().startswith("t") or len(lines) < 2:
        raise ValueError(f"trajectory.path: {path!r} is not a trajectory CSV (header 't,x,z,psi,...')")
    try:
        last = float(lines[-1].split(",")[0])
    except ValueError:
        raise ValueError(f"trajectory.path: {path!r}: bad time value in the last row") from None
    if not math.isfinite(last) or not 0.0 <= last <= MAX_TOTAL_TIME:
        raise ValueError(f"trajectory.path: {path!r}: last time {last!r} s is outside [0, {MAX_TOTAL_TIME:g}] s")
    return last
