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
from typing import Annotated

import yaml
from pydantic import Field, PrivateAttr, model_validator

from gpcbench.config._base import (
    _NB,
    MAX_PLAN_HORIZON,
    MAX_PREDICTION_BYTES,
    MAX_PREDICTION_HORIZON,
    MAX_STEPS,
    MAX_TEXT_LENGTH,
    MAX_TOTAL_TIME,
    FiniteFloat,
    NonNegFloat,
    PositiveFloat,
    Seconds,
    Vec3,
    Vec4,
    _Model,
)
from gpcbench.config.controller import (
    ControllerConfig,
    DiscretizationConfig,
    GPCConfig,
    KalmanObserverConfig,
    PSDConfig,
)
from gpcbench.config.robot import (
    DrivesConfig,
    EncoderConfig,
    FrictionConfig,
    GeometryConfig,
    IntegratorConfig,
    PlantConfig,
    PlatformConfig,
    RobotConfig,
)
from gpcbench.config.trajectory import (
    CircleConfig,
    FileTrajectoryConfig,
    LineConfig,
    PlanConfig,
    PlannedTrajectoryConfig,
    PointConfig,
    SCurveConfig,
    TrajectoryConfig,
    _file_duration,
)

__all__ = [
    "MAX_PREDICTION_HORIZON", "MAX_STEPS", "CircleConfig", "ControllerConfig", "DiscretizationConfig",
    "DrivesConfig", "EncoderConfig", "ExperimentConfig", "FileTrajectoryConfig", "FiniteFloat", "FrictionConfig",
    "GPCConfig", "GeometryConfig", "IntegratorConfig", "KalmanObserverConfig", "LineConfig", "NonNegFloat",
    "PSDConfig", "PlanConfig", "PlannedTrajectoryConfig", "PlantConfig", "PlatformConfig", "PointConfig",
    "PositiveFloat", "RobotConfig", "SCurveConfig", "SafetyConfig", "SimulationConfig", "TrajectoryConfig",
    "Vec3", "Vec4",
]


#: Longest settle phase [s]: it is simulated but not logged, so it is kept short.
MAX_SETTLE_TIME = 60.0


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
    max_saturated_steps: Annotated[int, Field(strict=True, ge=1, le=MAX_STEPS)] | None = None
    """Stop after this many consecutive saturated samples; null = never (only counted)."""


class SimulationConfig(_Model):
    """Closed-loop timing, seed and safety."""

    sample_time: Annotated[float, _NB, Field(ge=1e-5, le=10.0, allow_inf_nan=False)] = 0.02
    """t_s [s]: control sample time (the paper's 20 ms)."""
    duration: Seconds | None = None
    """Simulated time [s]; default trajectory duration + hold."""
    seed: Annotated[int, Field(strict=True, ge=0, le=2**63 - 1)] = 0
    """Seed of every random number (encoder noise)."""
    steady_state_window: Seconds = 1.0
    """Steady-state metrics average the last this many seconds [s]; must fit inside the hold."""
    settle_time: Annotated[float, _NB, Field(ge=0.0, le=MAX_SETTLE_TIME, allow_inf_nan=False)] = 1.0
    """Time [s] (at most 60 s) the controller holds the start pose before the reference starts (not logged), as in a
    lab run; 0 starts from rest with empty integrators, so the first samples show the load being taken up."""
    initial_pose_offset: Vec3 = (0.0, 0.0, 0.0)
    """Initial pose of the plant relative to the reference start [m, m, rad]."""
    safety: SafetyConfig = SafetyConfig()
    """Safety logic limits."""


# --------------------------------------------------------------------------- experiment
class ExperimentConfig(_Model):
    """One closed-loop experiment: the robot, the plant's mismatch, the controller, the reference.

    Frozen and validated: build one with :func:`gpcbench.load_config` (a YAML file or a dict,
    which also runs the numeric checks of :mod:`gpcbench.config.validate`) and derive others
    with :func:`gpcbench.replace`. Every section has defaults.

    Examples
    --------
    >>> cfg = ExperimentConfig()
    >>> cfg.controller.type, cfg.controller.variant, cfg.trajectory.type, cfg.simulation.sample_time
    ('gpc', 'incremental', 's-curve', 0.02)
    >>> print(cfg.to_yaml().splitlines()[0])
    name: experiment
    >>> len(cfg.sha256())
    64
    """

    name: Annotated[str, Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$")] = (
        "experiment"
    )
    """Experiment name (letters, digits, '.', '_', '-'); part of the run directory name."""
    description: Annotated[str, Field(max_length=MAX_TEXT_LENGTH)] = ""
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

    # Simulated time [s], computed once by the validator (a file trajectory's CSV is read once).
    _total_time: float = PrivateAttr(default=0.0)

    @model_validator(mode="after")
    def _cross_checks(self) -> ExperimentConfig:
        sim = self.simulation
        self._total_time = self._simulated_time()
        substep = sim.sample_time / self.plant.integrator.substeps
        if substep < 1e-6:
            raise ValueError(
                f"plant.integrator.substeps ({self.plant.integrator.substeps}) makes the integrator "
                f"step {substep:.3g} s; it must be >= 1e-6 s"
            )
        if self.total_time + sim.settle_time > MAX_TOTAL_TIME:
            raise ValueError(
                f"simulation runs {self.total_time:g} s plus a {sim.settle_time:g} s settle phase; at most "
                f"{MAX_TOTAL_TIME:g} s are supported (shorten simulation.duration, the trajectory or settle_time)"
            )
        steps = round(self.total_time / sim.sample_time)
        settle_steps = round(sim.settle_time / sim.sample_time)
        if steps + settle_steps > MAX_STEPS:
            raise ValueError(
                f"simulation runs {steps} samples plus {settle_steps} settle samples; at most {MAX_STEPS} "
                "are supported (shorten simulation.duration, the trajectory or settle_time, or raise sample_time)"
            )
        self._check_prediction_size()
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

    def _check_prediction_size(self) -> None:
        """Refuse horizons whose prediction matrices exceed :data:`MAX_PREDICTION_BYTES`.

        The controller's G is 3N x n_u N doubles; a plan forms no G (O(N) per solve), but its
        drive-limit rows are dense (:func:`~gpcbench.planning.constraints.drive_row_bytes`).
        """
        if isinstance(self.controller, GPCConfig):
            n = self.controller.prediction_horizon
            n_u = 4 if self.controller.inputs == "drives" else 3
            if n > MAX_PREDICTION_HORIZON:
                raise ValueError(f"controller.prediction_horizon is {n} samples; at most {MAX_PREDICTION_HORIZON} "
                                 "are supported")
            self._check_bytes("controller.prediction_horizon", n, 3 * n * n_u * n * 8)
        if self.plan is not None:
            n = self.plan.horizon(self.simulation.sample_time)
            if n > MAX_PLAN_HORIZON:
                raise ValueError(f"plan.max_horizon is {n} samples; at most {MAX_PLAN_HORIZON} are supported "
                                 "(shorten plan.duration or raise simulation.sample_time)")
            if self.plan.drive_force_max is not None or self.plan.drive_force_rate_max is not None:
                from gpcbench.planning.constraints import drive_row_bytes

                self._check_bytes("plan.max_horizon (with drive limits)", n,
                                  drive_row_bytes(n, self.plan.drive_force_rate_max is not None))

    @staticmethod
    def _check_bytes(field: str, n: int, size: int) -> None:
        if size > MAX_PREDICTION_BYTES:
            raise ValueError(f"{field} = {n} needs {size / 1e6:.1f} MB of prediction matrices; "
                             f"at most {MAX_PREDICTION_BYTES / 1e6:.0f} MB are supported")

    @property
    def total_time(self) -> float:
        """Simulated time [s]: simulation.duration, or trajectory duration + hold.

        Computed once when the config is validated.

        Examples
        --------
        >>> ExperimentConfig().total_time  # the default S: 4 s of motion, 2 s hold
        6.0
        """
        return self._total_time

    def _simulated_time(self) -> float:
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
        """Return the resolved config as YAML (every field, defaults included)."""
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)

    def sha256(self) -> str:
        """SHA-256 of the canonical JSON of the resolved config."""
        canonical = json.dumps(self.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canonical.encode()).hexdigest()
