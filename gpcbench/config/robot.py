"""Config sections of the nominal robot (``robot``) and the simulated plant (``plant``).

Units are SI throughout (m, rad, N, s, kg).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BeforeValidator, Field, model_validator

from gpcbench.config._base import _NB, PositiveFloat, Vec4, _Model, _not_bool

__all__ = [
    "DrivesConfig", "EncoderConfig", "FrictionConfig", "GeometryConfig", "IntegratorConfig", "PlantConfig",
    "PlatformConfig", "RobotConfig",
]


# --------------------------------------------------------------------------- robot
class GeometryConfig(_Model):
    """Guide layout of the 4-PRP Sliding Star (plant.md §9.1)."""

    guide_half_distance_x: Annotated[float, _NB, Field(ge=0.01, le=10.0, allow_inf_nan=False)] = 0.35
    """a [m]: the vertical guides of drives 1 and 2 are at x = -a and x = +a."""
    guide_half_distance_z: Annotated[float, _NB, Field(ge=0.01, le=10.0, allow_inf_nan=False)] = 0.35
    """b [m]: the horizontal guides of drives 3 and 4 are at z = +b and z = -b."""
    arm_length: Annotated[float, _NB, Field(ge=0.01, le=20.0, allow_inf_nan=False)] = 0.55
    """L_arm [m]: platform centre to arm tip (used for drawing and stroke checks)."""
    stroke: Annotated[float, _NB, Field(ge=0.001, le=10.0, allow_inf_nan=False)] = 0.20
    """Carriage stroke [m]: each drive position q_i must stay within +-stroke."""
    workspace: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (0.12, 0.12, 0.17453292519943295)
    """Workspace half-widths [m, m, rad] for |x|, |z|, |psi|; every reference pose must lie inside."""


class PlatformConfig(_Model):
    """The moving platform: hub and four arms."""

    mass: Annotated[float, _NB, Field(ge=0.01, le=1e4, allow_inf_nan=False)] = 3.0
    """m_p [kg]: platform mass (hub + 4 arms)."""
    inertia: Annotated[float, _NB, Field(ge=1e-6, le=1e4, allow_inf_nan=False)] = 0.12
    """I_p [kg m^2]: platform inertia about its centre."""
    sleeve_inertia: Annotated[float, _NB, Field(ge=0.0, le=1e3, allow_inf_nan=False)] = 2.0e-4
    """I_s [kg m^2]: inertia of each of the 4 pivoting sleeves (rotates with psi)."""


class DrivesConfig(_Model):
    """The four identical ball-screw drives (DC motor, gear, screw, carriage)."""

    carriage_mass: Annotated[float, _NB, Field(ge=0.0, le=1e3, allow_inf_nan=False)] = 0.8
    """m_c [kg]: carriage + sleeve mass of each drive."""
    motor_inertia: Annotated[float, _NB, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 1.1e-6
    """J_m [kg m^2]: motor rotor inertia."""
    gear_ratio: Annotated[float, _NB, Field(ge=0.01, le=1e4, allow_inf_nan=False)] = 3.0
    """i [-]: gear ratio motor : screw."""
    screw_lead: Annotated[float, _NB, Field(ge=1e-4, le=1.0, allow_inf_nan=False)] = 0.010
    """h [m/rev]: screw lead."""
    screw_inertia: Annotated[float, _NB, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 4.6e-6
    """J_s [kg m^2]: screw inertia."""
    efficiency: Annotated[float, BeforeValidator(_not_bool), Field(gt=0, le=1)] = 0.85
    """eta [-]: screw + gear efficiency; drive force F = eta i (2 pi / h) tau."""
    peak_torque: Annotated[float, _NB, Field(ge=1e-4, le=1e4, allow_inf_nan=False)] = 0.10
    """tau_pk [N m]: peak motor torque; sets the physical drive-force limit (~160 N)."""

    @property
    def force_per_torque(self) -> float:
        """Drive force per motor torque eta i 2 pi / h [N per N m]."""
        return self.efficiency * self.gear_ratio * 2.0 * math.pi / self.screw_lead

    @property
    def max_force(self) -> float:
        """Physical drive-force limit [N] from the peak torque."""
        return self.peak_torque * self.force_per_torque


class RobotConfig(_Model):
    """The nominal robot: what the controller's model believes."""

    configuration: Literal["vertical", "horizontal"] = "vertical"
    """vertical: the x-z plane is vertical and gravity acts along -z; horizontal: no gravity."""
    gravity: Annotated[float, _NB, Field(ge=0.01, le=100.0, allow_inf_nan=False)] = 9.81
    """g [m/s^2]: gravitational acceleration."""
    geometry: GeometryConfig = GeometryConfig()
    """Guide layout and workspace."""
    platform: PlatformConfig = PlatformConfig()
    """Platform mass properties."""
    drives: DrivesConfig = DrivesConfig()
    """Drive train parameters."""


# --------------------------------------------------------------------------- plant
class FrictionConfig(_Model):
    """Per-drive friction of the simulated plant (never in the controller's model)."""

    coulomb: Annotated[float, _NB, Field(ge=0.0, le=1e4, allow_inf_nan=False)] = 0.0
    """F_c [N]: Coulomb friction force per drive."""
    viscous: Annotated[float, _NB, Field(ge=0.0, le=1e6, allow_inf_nan=False)] = 0.0
    """b_v [N s/m]: viscous friction per drive."""
    stiction: Annotated[float, _NB, Field(ge=0.0, le=1e4, allow_inf_nan=False)] = 0.0
    """F_s [N]: breakaway (static) friction per drive; 0 disables it, otherwise >= coulomb."""
    stribeck_velocity: Annotated[float, _NB, Field(ge=1e-9, le=10.0, allow_inf_nan=False)] = 1.0e-3
    """v_s [m/s]: velocity over which stiction decays to Coulomb friction."""
    smoothing_velocity: Annotated[float, _NB, Field(ge=1e-9, le=10.0, allow_inf_nan=False)] = 5.0e-4
    """v_eps [m/s]: smoothing of sign(v) as tanh(v / v_eps); smaller is stiffer and needs more RK4 sub-steps."""

    @model_validator(mode="after")
    def _stiction_above_coulomb(self) -> FrictionConfig:
        if self.stiction > 0 and self.stiction < self.coulomb:
            raise ValueError(
                f"stiction ({self.stiction}) must be 0 or >= coulomb ({self.coulomb})"
            )
        return self


class EncoderConfig(_Model):
    """Incremental encoders on the motors."""

    counts_per_rev: Annotated[int, Field(strict=True, ge=1, le=10**7)] = 2000
    """Counts per motor revolution (500 lines x 4); resolution h / (i counts) ~ 1.67 um."""
    zero_offsets: Vec4 = (0.0, 0.0, 0.0, 0.0)
    """Zero offsets of the 4 drive measurements [m] (calibration error)."""
    noise: Annotated[float, _NB, Field(ge=0.0, le=1e6, allow_inf_nan=False)] = 0.0
    """Standard deviation of additive measurement noise [counts]."""


class IntegratorConfig(_Model):
    """How the plant's equations of motion are integrated over one sample."""

    method: Literal["rk4", "solve_ivp"] = "rk4"
    """rk4: fixed-step Runge-Kutta; solve_ivp: scipy's adaptive DOP853 (reference, slow)."""
    substeps: Annotated[int, Field(strict=True, ge=1, le=1000)] = 10
    """RK4 sub-steps per sample; the integrator step is sample_time / substeps."""


_Load = Annotated[float, _NB, Field(ge=-1e5, le=1e5, allow_inf_nan=False)]


class PlantConfig(_Model):
    """The simulated "real robot": the nominal robot plus mismatch the controller does not know."""

    payload_mass: Annotated[float, _NB, Field(ge=0.0, le=1e4, allow_inf_nan=False)] = 0.0
    """Unmodelled payload on the platform [kg] (adds weight and inertia)."""
    payload_inertia: Annotated[float, _NB, Field(ge=0.0, le=1e4, allow_inf_nan=False)] = 0.0
    """Unmodelled payload inertia about the platform centre [kg m^2]."""
    mass_error: Annotated[float, BeforeValidator(_not_bool), Field(gt=-1.0, le=100.0, allow_inf_nan=False)] = 0.0
    """Relative error of the true platform and carriage masses: m_true = (1 + e) m_nominal."""
    gravity_model_error: Annotated[
        float, BeforeValidator(_not_bool), Field(gt=-1.0, le=100.0, allow_inf_nan=False)
    ] = 0.0
    """Relative error of the controller's gravity model: G_model = (1 + e) G_true (-0.10 = model 10 % low)."""
    friction: FrictionConfig = FrictionConfig()
    """Drive friction (plant only)."""
    encoders: EncoderConfig = EncoderConfig()
    """Drive position measurement."""
    external_force: tuple[_Load, _Load, _Load] = (0.0, 0.0, 0.0)
    """Constant external load on the platform [N, N, N m] along x, z and about psi."""
    current_lag: Annotated[float, _NB, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.0
    """Time constant of the drives' current loop [s]; 0 = ideal force source."""
    integrator: IntegratorConfig = IntegratorConfig()
    """Plant integrator."""
