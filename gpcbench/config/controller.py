"""Config section ``controller``: GPC or PSD (a discriminated union on ``type``), and the observer."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from gpcbench.config._base import _NB, MAX_PREDICTION_HORIZON, NonNegFloat, _Model

__all__ = [
    "ConstraintsConfig", "ControllerConfig", "DiscretizationConfig", "GPCConfig", "KalmanObserverConfig",
    "ModelObserverConfig", "ObserverConfig", "PSDConfig", "PreloadConfig", "TrueStateObserverConfig",
]

_Force = Annotated[float, _NB, Field(gt=0, le=1e7, allow_inf_nan=False)]
_Bound = Annotated[float, _NB, Field(ge=-1e7, le=1e7, allow_inf_nan=False)]
_Sign = Literal[-1, 1]


# --------------------------------------------------------------------------- controller
class KalmanObserverConfig(_Model):
    """Model-free per-axis steady-state Kalman filter on the triple integrator [y, y', y''] (gpc.md §5.4)."""

    type: Literal["triple_integrator", "kalman"] = "triple_integrator"
    """Observer type (kalman: the old name of triple_integrator)."""
    measurement_std: Annotated[float, _NB, Field(ge=1e-12, le=1.0, allow_inf_nan=False)] = 1.5e-6
    """Standard deviation of the forward-kinematics position measurement [m] (x, z)."""
    rotation_measurement_std: Annotated[float, _NB, Field(ge=1e-12, le=1.0, allow_inf_nan=False)] = 5.0e-6
    """Standard deviation of the measured rotation psi [rad]."""
    jerk_std: Annotated[float, _NB, Field(ge=1e-6, le=1e9, allow_inf_nan=False)] = 1.0e3
    """Process noise: standard deviation of the white jerk driving x and z [m/s^3]."""
    rotation_jerk_std: Annotated[float, _NB, Field(ge=1e-6, le=1e9, allow_inf_nan=False)] = 3.0e3
    """Process noise of psi [rad/s^3]."""


_Rate = Annotated[float, _NB, Field(gt=0, le=1e9, allow_inf_nan=False)]
_Std = Annotated[float, _NB, Field(ge=0, le=1e9, allow_inf_nan=False)]


class ModelObserverConfig(_Model):
    """Kalman filter on the controller's linearized model and the forces sent, with a force disturbance.

    README "The observer". The measurement noise comes from the encoders (plant.encoders:
    count/sqrt(12) and the noise, through the forward kinematics).
    """

    type: Literal["model"] = "model"
    """Observer type."""
    disturbance_rate: _Rate = 3.0
    """Random-walk intensity of the unknown force on x and z [N/sqrt(s)]: it is expected to drift by
    about rate * sqrt(T) over a time T (larger: a faster, noisier disturbance estimate)."""
    rotation_disturbance_rate: _Rate = 0.3
    """Random-walk intensity of the unknown torque on psi [N m/sqrt(s)]."""
    force_noise: _Std = 0.0
    """Intensity of a white force on x and z, sqrt(PSD) [N sqrt(s)]: model error from instant to instant
    (larger: the filter trusts the model less and the measured pose more)."""
    rotation_force_noise: _Std = 0.0
    """Intensity of a white torque on psi [N m sqrt(s)]."""


class TrueStateObserverConfig(_Model):
    """Oracle: the controller gets the true plant state [y, y', y''] (for comparisons; no real robot has it)."""

    type: Literal["true_state"] = "true_state"
    """Observer type."""


ObserverConfig = Annotated[KalmanObserverConfig | ModelObserverConfig | TrueStateObserverConfig,
                           Field(discriminator="type")]
"""The state observer: triple_integrator (kalman), model or true_state."""


class DiscretizationConfig(_Model):
    """Continuous-to-discrete conversion of the model (paper eq. 15)."""

    method: Literal["series", "zoh"] = "series"
    """series: truncated exponential series (the paper's); zoh: exact matrix exponential."""
    order: Annotated[int, Field(strict=True, ge=1, le=30)] = 12
    """K: highest power kept in the truncated series (method series only); 12 matches exact ZOH to ~1e-15 at 20 ms."""


class PreloadConfig(_Model):
    """Keep every drive force away from zero in a fixed sign (through the null space of J^T)."""

    min_force: _Force
    """m [N]: s_i F_i >= m for every drive i at every sample."""
    signs: tuple[_Sign, _Sign, _Sign, _Sign] | None = None
    """s_i = +1 or -1 per drive; default: the signs of the nominal gravity drive forces at the start pose."""
    internal_force_weight: Annotated[float, _NB, Field(gt=0, le=1.0, allow_inf_nan=False)] = 1.0e-4
    """Input weight on the internal (null-space) force relative to lambda_u [-]: the internal force moves
    nothing, so it is nearly free and the preload does not disturb tracking; 1 = the plain lambda_u."""


class ConstraintsConfig(_Model):
    """Hard (or soft) limits of the constrained GPC on the absolute drive forces F = to_actuator(u, y)."""

    drive_force_max: _Force | tuple[tuple[_Bound, _Bound], tuple[_Bound, _Bound], tuple[_Bound, _Bound],
                                    tuple[_Bound, _Bound]] | None = None
    """|F_i| <= this [N], or one [min, max] pair per drive [N]; null: no force limit."""
    drive_force_rate_max: _Force | None = None
    """|F_i(k) - F_i(k-1)| / t_s <= this [N/s]; null: no rate limit."""
    preload: PreloadConfig | None = None
    """s_i F_i >= min_force for every drive (drive inputs only); null: none."""
    soft: bool = False
    """true: one shared slack with an exact penalty, so an infeasible step degrades (metrics report the
    violation); false: an infeasible step ends the run with a safety stop naming the constraint."""
    slack_weight: Annotated[float, _NB, Field(gt=0, le=1e12, allow_inf_nan=False)] = 1.0e3
    """Penalty weight of the slack eps [N] (soft only): weight * (eps + eps^2) is added to the criterion."""
    constraint_horizon: Annotated[int, Field(strict=True, ge=1)] | None = None
    """N_c [samples]: moves constrained, <= control horizon; default the whole control horizon."""

    @model_validator(mode="after")
    def _ranges(self) -> ConstraintsConfig:
        if isinstance(self.drive_force_max, tuple):
            for i, (lo, hi) in enumerate(self.drive_force_max):
                if not lo < hi:
                    raise ValueError(f"drive_force_max: drive {i + 1}: min ({lo:g} N) must be less than max ({hi:g} N)")
        if self.drive_force_max is None and self.drive_force_rate_max is None and self.preload is None:
            raise ValueError("constraints: set drive_force_max, drive_force_rate_max or preload (or omit the section)")
        return self

    def bounds(self) -> tuple[list[float], list[float]]:
        """Lower and upper force bounds per drive [N] before the preload (inf when unlimited)."""
        f = self.drive_force_max
        if f is None:
            return [-float("inf")] * 4, [float("inf")] * 4
        if isinstance(f, tuple):
            return [p[0] for p in f], [p[1] for p in f]
        return [-f] * 4, [f] * 4


class GPCConfig(_Model):
    """State-space Generalized Predictive Control (paper §3)."""

    type: Literal["gpc"] = "gpc"
    """Controller type."""
    variant: Literal["absolute", "incremental"] = "incremental"
    """absolute: inputs u (eqs. 13-16); incremental: integrator added, input u' (eqs. 18-22)."""
    prediction_horizon: Annotated[int, Field(strict=True, ge=1, json_schema_extra={
        "maximum": MAX_PREDICTION_HORIZON})] = 10
    """N [samples]: horizon of optimization."""
    control_horizon: Annotated[int, Field(strict=True, ge=1)] | None = None
    """Nu [samples]: control horizon, <= N; default N."""
    insensitivity_horizon: Annotated[int, Field(strict=True, ge=0)] = 0
    """No [samples]: initial insensitivity horizon, < N."""
    output_weight: NonNegFloat | tuple[NonNegFloat, NonNegFloat, NonNegFloat] = 1.0
    """lambda_y: square-root output weight (diagonal of Q_y), per output [1/m, 1/m, 1/rad] or one value."""
    input_weight: NonNegFloat | list[NonNegFloat] = 3.0e-5
    """lambda_u: square-root input weight (diagonal of Q_u) [1/N] (incremental: [s/N]); one value or one per input."""
    inputs: Literal["drives", "generalized"] = "drives"
    """drives: GPC computes the 4 drive forces (g = M^-1 J^T); generalized: 3 generalized forces,
    then the minimum-norm distribution to the drives."""
    linearization: Literal["difference", "tangent"] = "difference"
    """difference: the paper's exact linearization by differences (eqs. 4-12); tangent: Jacobian at the point."""
    kappa: Annotated[float, _NB, Field(ge=1e-15, le=1e-3, allow_inf_nan=False)] = 1.0e-8
    """kappa: substitute for zero state components in the difference linearization."""
    gravity_feedforward: bool = True
    """Add the model's gravity drive forces F_g (paper eq. 3); false only for studies."""
    discretization: DiscretizationConfig = DiscretizationConfig()
    """Model discretization."""
    increment: Literal["continuous", "discrete"] = "discrete"
    """Incremental variant only. continuous: the paper's model of u' held over the sample (u ramps inside it,
    eqs. 18-22); discrete: the step Delta u = t_s u' on the ZOH model, which describes what the drives get."""
    compiled: Literal["auto", "always", "never"] = "auto"
    """Model stages as numba kernels (~30 us less per N = 10 step; numba costs the process 0.5-1 s and ~110 MB).
    auto: only where numba is loaded anyway (constraints, horizons of the Riccati recursion); always; never."""
    observer: ObserverConfig = ModelObserverConfig()
    """State observer supplying [y, y', y'']."""
    constraints: ConstraintsConfig | None = None
    """Drive-force, force-rate and preload limits as constraints of the GPC solve; null: unconstrained."""

    @model_validator(mode="after")
    def _horizons(self) -> GPCConfig:
        n = self.prediction_horizon
        if n > MAX_PREDICTION_HORIZON:
            raise ValueError(
                f"prediction_horizon ({n}) exceeds the supported maximum {MAX_PREDICTION_HORIZON}"
            )
        if self.control_horizon is not None and self.control_horizon > n:
            raise ValueError(
                f"control_horizon ({self.control_horizon}) must not exceed "
                f"prediction_horizon ({n})"
            )
        if self.insensitivity_horizon >= n:
            raise ValueError(
                f"insensitivity_horizon ({self.insensitivity_horizon}) must be less than "
                f"prediction_horizon ({n})"
            )
        if isinstance(self.input_weight, list):
            expected = 4 if self.inputs == "drives" else 3
            if len(self.input_weight) not in (1, expected):
                raise ValueError(
                    f"input_weight has {len(self.input_weight)} values; expected 1 or {expected} "
                    f"for inputs={self.inputs}"
                )
        c = self.constraints
        if c is not None:
            if c.constraint_horizon is not None and c.constraint_horizon > self.nu:
                raise ValueError(
                    f"constraints.constraint_horizon ({c.constraint_horizon}) must not exceed the control "
                    f"horizon ({self.nu})")
            if c.preload is not None and self.inputs != "drives":
                raise ValueError("constraints.preload needs inputs: drives (the generalized-force distribution "
                                 "is minimum-norm and has no internal force to set)")
            weights = self.input_weight if isinstance(self.input_weight, list) else [self.input_weight]
            if min(weights) <= 0:
                raise ValueError("constraints need input_weight > 0 on every input (a strictly convex problem)")
        return self

    @property
    def nu(self) -> int:
        """Control horizon with the default applied."""
        return self.control_horizon if self.control_horizon is not None else self.prediction_horizon


class PSDConfig(_Model):
    """Four independent positional PSD (discrete PID) loops on the drives (gpc.md §7)."""

    type: Literal["psd"] = "psd"
    """Controller type."""
    gain: Annotated[float, _NB, Field(ge=1e-6, le=1e9, allow_inf_nan=False)] = 5.0e3
    """K_p [N/m]: proportional gain of each drive loop."""
    integral_time: Annotated[float, _NB, Field(ge=1e-6, le=1e6, allow_inf_nan=False)] | None = 0.16
    """T_i [s]: integral time; null disables the summation term."""
    derivative_time: Annotated[float, _NB, Field(ge=0.0, le=1e3, allow_inf_nan=False)] = 0.064
    """T_d [s]: derivative time."""
    derivative_filter: Annotated[float, _NB, Field(ge=1e-3, le=1e6, allow_inf_nan=False)] = 10.0
    """N_f [-]: derivative filter, T_d s / (1 + T_d s / N_f)."""
    gravity_feedforward: bool = False
    """Add the model's gravity drive forces; the classical PSD has none (integrators take up gravity)."""
    observer: ObserverConfig = KalmanObserverConfig()
    """Observer run alongside for logging the estimate (PSD does not use it)."""


ControllerConfig = Annotated[GPCConfig | PSDConfig, Field(discriminator="type")]
