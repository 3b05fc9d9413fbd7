"""Experiment configuration: pydantic models, loading, dotted overrides.

An experiment is one YAML file with five sections (``robot``, ``plant``,
``controller``, ``trajectory``, ``simulation``) plus a ``name``. Every model is
frozen and forbids unknown keys, so a misspelt key is an error rather than a
silently ignored setting. Every field carries a docstring with its unit and,
where one exists, the paper's symbol; those docstrings are the help text of
``gpcbench schema``.

Units are SI throughout (m, rad, N, s, kg). Angles are radians.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

#: Largest prediction horizon accepted; G alone is (3N x 4N) doubles and the
#: step cost grows as N^3, so N = 500 already takes seconds per sample.
MAX_PREDICTION_HORIZON = 500
#: Largest number of simulated samples (a 2-hour run at 50 Hz).
MAX_STEPS = 360_000


class _Model(BaseModel):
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
    mass_error: Annotated[float, BeforeValidator(_not_bool), Field(gt=-1.0, allow_inf_nan=False)] = 0.0
    """Relative error of the true platform and carriage masses: m_true = (1 + e) m_nominal."""
    gravity_model_error: Annotated[float, BeforeValidator(_not_bool), Field(gt=-1.0, allow_inf_nan=False)] = 0.0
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


# --------------------------------------------------------------------------- trajectory
class _TrajectoryBase(_Model):
    hold: NonNegFloat = 2.0
    """Time the reference holds its end pose after the motion [s] (judges the steady state)."""


class SCurveConfig(_TrajectoryBase):
    """The paper's S test (plant.md §9.7): an S in the x-z plane with a rotation profile."""

    type: Literal["s-curve"] = "s-curve"
    """Trajectory type."""
    duration: PositiveFloat = 4.0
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
    duration: PositiveFloat = 2.0
    """Duration of the motion [s]."""


class PointConfig(_TrajectoryBase):
    """Point-to-point move from start (default home) to a target with quintic timing."""

    type: Literal["point"] = "point"
    """Trajectory type."""
    start: Vec3 = (0.0, 0.0, 0.0)
    """Start pose [m, m, rad]."""
    target: Vec3 = (0.05, 0.05, 0.05)
    """Target pose [m, m, rad]."""
    duration: PositiveFloat = 1.5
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
    duration: PositiveFloat = 4.0
    """Duration of the motion [s]."""


class FileTrajectoryConfig(_TrajectoryBase):
    """A reference read from a CSV (the trajectory.csv that `gpcbench plan` writes)."""

    type: Literal["file"] = "file"
    """Trajectory type."""
    path: str
    """CSV path; relative paths are resolved against the config file's folder."""




# --------------------------------------------------------------------------- simulation
class SafetyConfig(_Model):
    """Limits of the safety logic; crossing one ends the run with status safety_stop."""

    max_drive_force: Annotated[float, _NB, Field(ge=1e-3, le=1e7, allow_inf_nan=False)] = 160.0
    """Commanded drive forces are clipped to +-this [N]; each clipped step is counted."""
    position_limit: tuple[PositiveFloat, PositiveFloat] = (0.15, 0.15)
    """|x|, |z| limits of the true platform pose [m]."""
    rotation_limit: PositiveFloat = 0.2617993877991494
    """|psi| limit [rad] (15 deg)."""
    max_condition_number: PositiveFloat = 50.0
    """Largest cond(J) accepted before the pose counts as singular."""
    max_tracking_error: PositiveFloat = 0.05
    """Position error at which the run is stopped as diverging [m]."""
    max_saturated_steps: Annotated[int, Field(strict=True, ge=1)] | None = None
    """Stop after this many consecutive saturated samples; null = never (only counted)."""


class SimulationConfig(_Model):
    """Closed-loop timing, seed and safety."""

    sample_time: Annotated[float, _NB, Field(ge=1e-5, le=10.0, allow_inf_nan=False)] = 0.02
    """t_s [s]: control sample time (the paper's 20 ms)."""
    duration: PositiveFloat | None = None
    """Simulated time [s]; default trajectory duration + hold."""
    seed: Annotated[int, Field(strict=True, ge=0)] = 0
    """Seed of every random number (encoder noise)."""
    steady_state_window: PositiveFloat = 1.0
    """Steady-state metrics average the last this many seconds [s]; must fit inside the hold."""
    settle_time: NonNegFloat = 1.0
    """Time [s] the controller holds the start pose before the reference starts (not logged), as in a
    lab run; 0 starts from rest with empty integrators, so the first samples show the load being taken up."""
    initial_pose_offset: Vec3 = (0.0, 0.0, 0.0)
    """Initial pose of the plant relative to the reference start [m, m, rad]."""
    safety: SafetyConfig = SafetyConfig()
    """Safety logic limits."""


# --------------------------------------------------------------------------- planning
class PlanConfig(_Model):
    """Quadratically-optimal trajectory planning (paper §3.3, eqs. 31-32; gpc.md §6).

    GPC on the nominal robot model from ``start`` (at rest) to ``end`` with N = N_max and
    N_o = N - k: only the last k planned poses and every input of the horizon are weighted,
    a soft terminal constraint plus minimum input energy. With the defaults the end is
    reached at N_max within about 1e-6 mm and the progress follows 3s^2 - 2s^3 within 0.7 %.
    """

    start: Vec3 = (-0.08, -0.08, 0.0)
    """Start pose [m, m, rad]."""
    end: Vec3 = (0.08, 0.08, 0.087266)
    """End pose [m, m, rad]."""
    duration: PositiveFloat | None = 2.0
    """Planned motion time [s]; sets N_max = duration / sample_time (give this or max_horizon)."""
    max_horizon: Annotated[int, Field(strict=True, ge=2)] | None = None
    """N_max [samples]: the first (longest) horizon; default duration / sample_time."""
    min_horizon: Annotated[int, Field(strict=True, ge=1)] = 12
    """N_min [samples]: the horizon stops shrinking here (paper: k < N_min < ~20)."""
    variant: Literal["absolute", "incremental"] = "absolute"
    """Model order k: absolute (k = 2, position and velocity) or incremental (k = 3)."""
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
    hold: NonNegFloat = 1.0
    """Time the planned trajectory rests at the end pose after N_max samples [s]."""

    @model_validator(mode="after")
    def _horizons(self) -> PlanConfig:
        if self.duration is None and self.max_horizon is None:
            raise ValueError("give plan.duration or plan.max_horizon")
        if self.max_horizon is not None and self.max_horizon > MAX_PREDICTION_HORIZON:
            raise ValueError(
                f"max_horizon ({self.max_horizon}) exceeds the supported maximum {MAX_PREDICTION_HORIZON}"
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


# --------------------------------------------------------------------------- experiment
class ExperimentConfig(_Model):
    """One closed-loop experiment."""

    name: Annotated[str, Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$")] = (
        "experiment"
    )
    """Experiment name (letters, digits, '.', '_', '-'); part of the run directory name."""
    description: str = ""
    """Free text: what the experiment shows and why its weights are chosen."""
    robot: RobotConfig = RobotConfig()
    """The nominal robot (the controller's model)."""
    plant: PlantConfig = PlantConfig()
    """The simulated real robot and its mismatch."""
    controller: ControllerConfig = GPCConfig()
    """GPC or PSD."""
    trajectory: TrajectoryConfig = SCurveConfig()
    """Reference trajectory."""
    simulation: SimulationConfig = SimulationConfig()
    """Timing, seed, safety."""
    plan: PlanConfig | None = None
    """Trajectory planning (`gpcbench plan`, and trajectory type `planned`)."""

    @model_validator(mode="after")
    def _cross_checks(self) -> ExperimentConfig:
        sim = self.simulation
        substep = sim.sample_time / self.plant.integrator.substeps
        if substep < 1e-6:
            raise ValueError(
                f"plant.integrator.substeps ({self.plant.integrator.substeps}) makes the integrator "
                f"step {substep:.3g} s; it must be >= 1e-6 s"
            )
        steps = round(self.total_time / sim.sample_time)
        if steps > MAX_STEPS:
            raise ValueError(
                f"simulation runs {steps} samples; at most {MAX_STEPS} are supported "
                "(shorten simulation.duration or the trajectory)"
            )
        if isinstance(self.trajectory, PlannedTrajectoryConfig) and self.plan is None:
            raise ValueError("trajectory.type 'planned' needs a plan section")
        if self.plan is not None:
            n_max = self.plan.horizon(sim.sample_time)
            if self.plan.min_horizon > n_max:
                raise ValueError(
                    f"plan.min_horizon ({self.plan.min_horizon}) must not exceed plan.max_horizon "
                    f"({n_max} samples)"
                )
        if steps < 2:
            raise ValueError("simulation: the run must last at least 2 samples")
        if sim.steady_state_window > self.total_time:
            raise ValueError(
                f"simulation.steady_state_window ({sim.steady_state_window} s) exceeds the "
                f"simulated time ({self.total_time:g} s)"
            )
        return self

    @property
    def total_time(self) -> float:
        """Simulated time [s]: simulation.duration, or trajectory duration + hold."""
        if self.simulation.duration is not None:
            return self.simulation.duration
        traj = self.trajectory
        if isinstance(traj, FileTrajectoryConfig):
            # The file's own length is only known once it is read (build checks it).
            return traj.hold + _file_duration(traj.path)
        if isinstance(traj, PlannedTrajectoryConfig):
            plan = self.plan
            n_max = plan.horizon(self.simulation.sample_time) if plan is not None else 0
            return n_max * self.simulation.sample_time + traj.hold
        return traj.duration + traj.hold

    def to_yaml(self) -> str:
        """The resolved config as YAML (every field, defaults included)."""
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)

    def sha256(self) -> str:
        """SHA-256 of the canonical JSON of the resolved config."""
        canonical = json.dumps(self.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canonical.encode()).hexdigest()


def _file_duration(path: str) -> float:
    """Last time stamp of a trajectory CSV [s] (only the first column is read)."""
    try:
        with open(path, encoding="utf-8") as fh:
            header = fh.readline()
            last = None
            for line in fh:
                if line.strip():
                    last = line
    except OSError as exc:
        raise ValueError(f"trajectory.path: cannot read {path!r}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ValueError(f"trajectory.path: {path!r} is not UTF-8 text") from None
    if not header.strip().startswith("t") or last is None:
        raise ValueError(f"trajectory.path: {path!r} is not a trajectory CSV (header 't,x,z,psi,...')")
    try:
        return float(last.split(",")[0])
    except ValueError:
        raise ValueError(f"trajectory.path: {path!r}: bad time value in the last row") from None
