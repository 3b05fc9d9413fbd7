"""Config section ``controller``: GPC or PSD (a discriminated union on ``type``), and the observer."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from gpcbench.config._base import _NB, MAX_PREDICTION_HORIZON, NonNegFloat, _Model

__all__ = ["ControllerConfig", "DiscretizationConfig", "GPCConfig", "KalmanObserverConfig", "PSDConfig"]


# --------------------------------------------------------------------------- controller
class KalmanObserverConfig(_Model):
    """Per-axis steady-state Kalman filter on [y, y', y''] (gpc.md §5.4)."""

    type: Literal["kalman"] = "kalman"
    """Observer type."""
    measurement_std: Annotated[float, _NB, Field(ge=1e-12, le=1.0, allow_inf_nan=False)] = 1.5e-6
    """Standard deviation of the forward-kinematics position measurement [m] (x, z)."""
    rotation_measurement_std: Annotated[float, _NB, Field(ge=1e-12, le=1.0, allow_inf_nan=False)] = 5.0e-6
    """Standard deviation of the measured rotation psi [rad]."""
    jerk_std: Annotated[float, _NB, Field(ge=1e-6, le=1e9, allow_inf_nan=False)] = 1.0e3
    """Process noise: standard deviation of the white jerk driving x and z [m/s^3]."""
    rotation_jerk_std: Annotated[float, _NB, Field(ge=1e-6, le=1e9, allow_inf_nan=False)] = 3.0e3
    """Process noise of psi [rad/s^3]."""


class DiscretizationConfig(_Model):
    """Continuous-to-discrete conversion of the model (paper eq. 15)."""

    method: Literal["series", "zoh"] = "series"
    """series: truncated exponential series (the paper's); zoh: exact matrix exponential."""
    order: Annotated[int, Field(strict=True, ge=1, le=30)] = 12
    """K: highest power kept in the truncated series (method series only); 12 matches exact ZOH to ~1e-15 at 20 ms."""


class GPCConfig(_Model):
    """State-space Generalized Predictive Control (paper §3)."""

    type: Literal["gpc"] = "gpc"
    """Controller type."""
    variant: Literal["absolute", "incremental"] = "incremental"
    """absolute: inputs u (eqs. 13-16); incremental: integrator added, input u' (eqs. 18-22)."""
    prediction_horizon: Annotated[int, Field(strict=True, ge=1)] = 10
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
    observer: KalmanObserverConfig = KalmanObserverConfig()
    """State observer supplying [y, y', y'']."""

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
    observer: KalmanObserverConfig = KalmanObserverConfig()
    """Observer run alongside for logging the estimate (PSD does not use it)."""


ControllerConfig = Annotated[GPCConfig | PSDConfig, Field(discriminator="type")]
