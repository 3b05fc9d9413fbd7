"""Config -> numeric objects, in one place.

The numerics modules take arrays and plain parameters and never see a config; this module is
where an :class:`~gpcbench.config.ExperimentConfig` becomes a robot, a plant, an observer, a
policy, a reference and a safety monitor (:func:`build_experiment` makes them all).

Controllers and trajectories are chosen by the ``type`` of their config section through two
registries, :data:`CONTROLLER_BUILDERS` and :data:`TRAJECTORY_BUILDERS`: a new type is one
function and one entry. The config models are needed here only as types; this module reads
their fields, so the config package can use it for its numeric checks
(:mod:`gpcbench.config.validate`) without an import cycle.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeAlias

import numpy as np

from gpcbench import trajectory as T
from gpcbench.control.constrained import DriveConstraints
from gpcbench.control.estimator import DisturbanceObserver, input_of, measurement_covariance
from gpcbench.control.gpc import GPCController
from gpcbench.control.model import RobotModel
from gpcbench.control.observer import KalmanObserver, TrueStateObserver
from gpcbench.control.psd import PSDController
from gpcbench.errors import ConfigError
from gpcbench.planning import Box, Circle, PlanLimits, PlanResult, drive_columns, plan_trajectory, robot_dynamics
from gpcbench.plant import DriveParameters, EncoderParameters, FrictionParameters, Plant
from gpcbench.policy import GPCPolicy, PSDPolicy
from gpcbench.robot import RobotParameters, SlidingStar
from gpcbench.safety import SafetyLimits, SafetyMonitor

if TYPE_CHECKING:  # the models are only types here (see the module docstring)
    from gpcbench.config.models import (
        ControllerConfig,
        ExperimentConfig,
        GPCConfig,
        PlanConfig,
        PSDConfig,
        RobotConfig,
        TrajectoryConfig,
    )

__all__ = [
    "CONTROLLER_BUILDERS", "PLAN_SUBSTEPS", "TRAJECTORY_BUILDERS", "Experiment", "Policy", "build_constraints",
    "build_experiment", "build_model", "build_observer", "build_plan", "build_plant", "build_plant_robot",
    "build_policy", "build_robot", "build_safety", "build_trajectory", "constraint_bounds", "controller_label",
    "robot_parameters",
]

#: What the loop's ``step`` sees: GPC or PSD behind one signature (:mod:`gpcbench.policy`).
Policy: TypeAlias = GPCPolicy | PSDPolicy
#: The observers behind the loop's ``reset``/``step``/``update`` (:mod:`gpcbench.control.observer`).
Observer: TypeAlias = KalmanObserver | DisturbanceObserver | TrueStateObserver

#: RK4 sub-steps per sample when the planner simulates the nominal robot.
PLAN_SUBSTEPS = 10


# --------------------------------------------------------------------------- robot and plant
def robot_parameters(robot: RobotConfig) -> RobotParameters:
    """Nominal robot parameters from the ``robot`` section.

    Parameters
    ----------
    robot : RobotConfig
        The ``robot`` section.

    Returns
    -------
    RobotParameters
        Geometry, masses and drive train in SI units.
    """
    g, p, d = robot.geometry, robot.platform, robot.drives
    return RobotParameters(
        a=g.guide_half_distance_x,
        b=g.guide_half_distance_z,
        platform_mass=p.mass,
        platform_inertia=p.inertia,
        sleeve_inertia=p.sleeve_inertia,
        carriage_mass=d.carriage_mass,
        motor_inertia=d.motor_inertia,
        gear_ratio=d.gear_ratio,
        screw_lead=d.screw_lead,
        screw_inertia=d.screw_inertia,
        gravity=robot.gravity,
        vertical=robot.configuration == "vertical",
    )


def build_robot(cfg: ExperimentConfig) -> SlidingStar:
    """Build the nominal robot (the controller's model and the forward kinematics).

    Examples
    --------
    >>> from gpcbench.config import ExperimentConfig
    >>> round(build_robot(ExperimentConfig()).condition_number([0.0, 0.0, 0.0]), 3)
    2.02
    """
    return SlidingStar(robot_parameters(cfg.robot))


def build_plant_robot(cfg: ExperimentConfig) -> SlidingStar:
    """Build the true robot: nominal masses scaled by (1 + ``plant.mass_error``) plus the payload."""
    nominal = robot_parameters(cfg.robot)
    scale = 1.0 + cfg.plant.mass_error
    true = dataclasses.replace(
        nominal,
        platform_mass=scale * nominal.platform_mass + cfg.plant.payload_mass,
        platform_inertia=scale * nominal.platform_inertia + cfg.plant.payload_inertia,
        carriage_mass=scale * nominal.carriage_mass,
    )
    return SlidingStar(true)


def build_plant(cfg: ExperimentConfig) -> Plant:
    """Build the simulated plant (not yet reset; :func:`build_experiment` resets it)."""
    pl = cfg.plant
    return Plant(
        build_plant_robot(cfg),
        cfg.simulation.sample_time,
        friction=FrictionParameters(**pl.friction.model_dump()),
        encoders=EncoderParameters(**pl.encoders.model_dump()),
        drives=DriveParameters(max_force=cfg.robot.drives.max_force, current_lag=pl.current_lag),
        external_force=tuple(pl.external_force),
        integrator=pl.integrator.method,
        substeps=pl.integrator.substeps,
        seed=cfg.simulation.seed,
    )


# --------------------------------------------------------------------------- trajectories
TrajectoryBuilder: TypeAlias = "Callable[[TrajectoryConfig, ExperimentConfig | None], T.Trajectory]"


def _analytic(cls: type[T.Trajectory]) -> TrajectoryBuilder:
    """Builder of an analytic trajectory whose constructor takes the section's fields by name."""

    def build(traj: TrajectoryConfig, cfg: ExperimentConfig | None) -> T.Trajectory:
        return cls(**traj.model_dump(exclude={"type", "hold"}))

    build.__doc__ = f"Build a :class:`~gpcbench.trajectory.{cls.__name__}` from its config section."
    return build


def _file(traj: TrajectoryConfig, cfg: ExperimentConfig | None) -> T.Trajectory:
    """Read a trajectory CSV (``trajectory.path``)."""
    return T.FileTrajectory.from_csv(traj.path)  # type: ignore[union-attr]


def _planned(traj: TrajectoryConfig, cfg: ExperimentConfig | None) -> T.Trajectory:
    """Plan ``cfg.plan`` and track it, with the columns of the trajectory.csv ``gpcbench plan`` writes."""
    if cfg is None or cfg.plan is None:
        raise ConfigError("trajectory type 'planned' needs the experiment config with a plan section")
    s = build_plan(cfg).with_hold(cfg.plan.hold)
    return T.FileTrajectory(s["t"], s["pos"], s["vel"], s["acc"], hold=traj.hold,
                            extra=drive_columns(build_robot(cfg), s["pos"], s["actuator"]), source="plan")


#: ``trajectory.type`` -> builder ``(section, experiment or None) -> Trajectory``.
TRAJECTORY_BUILDERS: dict[str, TrajectoryBuilder] = {
    "s-curve": _analytic(T.SCurve),
    "line": _analytic(T.Line),
    "point": _analytic(T.Point),
    "circle": _analytic(T.Circle),
    "file": _file,
    "planned": _planned,
}


def build_trajectory(traj: TrajectoryConfig, cfg: ExperimentConfig | None = None) -> T.Trajectory:
    """Build the reference trajectory of a ``trajectory`` section.

    Parameters
    ----------
    traj : TrajectoryConfig
        The section; its ``type`` selects the builder in :data:`TRAJECTORY_BUILDERS`.
    cfg : ExperimentConfig, optional
        The whole experiment; needed for the type ``planned``, which is planned from
        ``cfg.plan`` (:func:`build_plan`) and returned as a
        :class:`~gpcbench.trajectory.FileTrajectory` with the samples and columns of the
        trajectory.csv that ``gpcbench plan`` writes (motion, then ``plan.hold`` at rest).

    Returns
    -------
    Trajectory
        w(t) with ``evaluate(t) -> (pos, vel, acc)``.

    Examples
    --------
    >>> from gpcbench.config import LineConfig
    >>> ref = build_trajectory(LineConfig(start=(0, 0, 0), end=(0.02, 0, 0), duration=1.0))
    >>> [round(float(v), 3) for v in ref.evaluate(0.5)[0]]
    [0.01, 0.0, 0.0]
    """
    return TRAJECTORY_BUILDERS[traj.type](traj, cfg)


@functools.lru_cache(maxsize=8)
def _plan_cached(plan: PlanConfig, robot_cfg: RobotConfig, sample_time: float) -> PlanResult:
    robot = SlidingStar(robot_parameters(robot_cfg))
    # The nominal robot: the plan knows nothing of the plant's mismatch.
    model = RobotModel(robot, inputs="drives", gravity_scale=1.0)
    qy = np.array(plan.output_weight, dtype=float)
    return plan_trajectory(
        model, plan.start, plan.end, sample_time, plan.horizon(sample_time), plan.min_horizon,
        variant=plan.variant, shrinking=plan.shrinking, output_weight=qy,
        input_weight=plan.input_weight, dynamics=robot_dynamics(robot, model),
        substeps=PLAN_SUBSTEPS, limits=plan_limits(plan, robot_cfg), arrival=plan.arrival,
    )


def plan_limits(plan: PlanConfig, robot_cfg: RobotConfig) -> PlanLimits:
    """Build the obstacles, clearance, footprint, workspace and drive limits of a plan section."""
    obstacles = [Circle(o.center, o.radius) if o.type == "circle" else Box(o.center, o.size, o.angle)
                 for o in plan.obstacles]
    return PlanLimits(obstacles, clearance=plan.clearance, footprint=plan.footprint,
                      workspace=robot_cfg.geometry.workspace, drive_force_max=plan.drive_force_max,
                      drive_force_rate_max=plan.drive_force_rate_max)


def build_plan(cfg: ExperimentConfig) -> PlanResult:
    """Plan ``cfg.plan`` on the nominal robot at ``cfg.simulation.sample_time``.

    Returns
    -------
    PlanResult
        Read-only arrays; cached per (plan, robot, sample time), so planning and then running
        the same plan plans once.
    """
    if cfg.plan is None:
        raise ConfigError("no plan section")
    return _plan_cached(cfg.plan, cfg.robot, float(cfg.simulation.sample_time))


# --------------------------------------------------------------------------- controllers
def build_model(cfg: ExperimentConfig, robot: SlidingStar) -> RobotModel:
    """Build the controller's model of the robot (nominal robot, scaled gravity)."""
    ctrl = cfg.controller
    return RobotModel(
        robot,
        inputs=getattr(ctrl, "inputs", "drives"),
        gravity_scale=1.0 + cfg.plant.gravity_model_error,
        gravity_feedforward=ctrl.gravity_feedforward,
    )


def build_observer(cfg: ExperimentConfig, plant: Plant | None = None, gpc: GPCController | None = None) -> Observer:
    """Build the observer of ``controller.observer`` (the loop's ``step``/``update`` interface).

    ``model``: the disturbance observer on the GPC's own linearization (`gpc`; without one, e.g.
    beside a PSD, it linearizes the model itself), its noise from ``plant.encoders`` at the start
    pose; ``true_state``: the oracle reading `plant`; ``triple_integrator`` (``kalman``): the
    model-free filter.
    """
    obs, dt = cfg.controller.observer, cfg.simulation.sample_time
    if obs.type == "true_state":
        if plant is None:
            raise ConfigError("controller.observer.type true_state needs the plant it reads")
        return TrueStateObserver(3, dt, lambda: (plant.y, plant.ydot))
    if obs.type != "model":
        return KalmanObserver(3, dt, measurement_std=np.array([obs.measurement_std, obs.measurement_std,
                                                               obs.rotation_measurement_std]),
                              jerk_std=np.array([obs.jerk_std, obs.jerk_std, obs.rotation_jerk_std]))
    robot = build_robot(cfg)
    model = build_model(cfg, robot)
    if gpc is None:
        source = GPCController(model, dt, prediction_horizon=1, input_weight=1.0).linearize  # its own
    else:
        source = gpc.linearized  # the model the GPC solved with this sample
    pose = np.asarray(build_trajectory(cfg.trajectory, cfg).evaluate(0.0)[0], dtype=float).reshape(3)
    enc, p = cfg.plant.encoders, robot.params
    R = measurement_covariance(robot.jacobian(pose), p.screw_lead / (p.gear_ratio * enc.counts_per_rev), enc.noise)
    return DisturbanceObserver(3, model.nu, dt, source, functools.partial(input_of, model), R,
                               robot.mass_matrix(pose), [obs.disturbance_rate] * 2 + [obs.rotation_disturbance_rate],
                               [obs.force_noise] * 2 + [obs.rotation_force_noise])


def _gpc_policy(ctrl: GPCConfig, cfg: ExperimentConfig, robot: SlidingStar, reference: T.Trajectory) -> GPCPolicy:
    """GPC (absolute or incremental) with the reference preview."""
    dt = cfg.simulation.sample_time
    weights = ctrl.input_weight
    if isinstance(weights, list) and len(weights) == 1:
        weights = weights[0]
    input_weight = np.array(weights, dtype=float)
    preload = ctrl.constraints.preload if ctrl.constraints is not None else None
    if preload is not None:  # W = diag(λu) (I − (1 − ε) n nᵀ): the internal force n is nearly free
        n = robot.null_space(np.zeros(3))
        scale = 1.0 - preload.internal_force_weight
        input_weight = np.broadcast_to(input_weight, (4,))[:, None] * (np.eye(4) - scale * np.outer(n, n))
    gpc = GPCController(
        build_model(cfg, robot),
        dt,
        prediction_horizon=ctrl.prediction_horizon,
        control_horizon=ctrl.nu,
        insensitivity_horizon=ctrl.insensitivity_horizon,
        output_weight=np.array(ctrl.output_weight, dtype=float),
        input_weight=input_weight,
        variant=ctrl.variant,
        linearization=ctrl.linearization,
        discretization=ctrl.discretization.method,
        series_order=ctrl.discretization.order,
        kappa=ctrl.kappa,
        constraints=build_constraints(ctrl, cfg, robot, reference),
        increment=ctrl.increment, compiled=ctrl.compiled,
    )
    return GPCPolicy(gpc, reference, dt)


def constraint_bounds(ctrl: GPCConfig, robot: SlidingStar, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-drive force bounds [N] (4,), (4,) of ``controller.constraints`` with the preload folded in.

    The preload s_i F_i >= m raises the lower bound to m (s_i = +1) or lowers the upper bound
    to -m (s_i = -1); the default signs are those of the nominal gravity drive forces at the
    pose `start` (3,) [m, m, rad].

    Raises
    ------
    ConfigError
        When a default sign is undefined (a gravity force of zero) or a bound pair becomes empty.
    """
    c = ctrl.constraints
    assert c is not None
    lo, hi = (np.array(b, dtype=float) for b in c.bounds())
    if c.preload is not None:
        m = c.preload.min_force
        if c.preload.signs is not None:
            signs = np.array(c.preload.signs, dtype=float)
        else:
            f_g = robot.gravity_drive_forces(start)
            if np.any(np.abs(f_g) < 1e-9):
                raise ConfigError("controller.constraints.preload.signs: the gravity drive forces at the start "
                                  "pose have a zero entry (horizontal robot?); give the signs explicitly")
            signs = np.sign(f_g)
        lo = np.where(signs > 0, np.maximum(lo, m), lo)
        hi = np.where(signs < 0, np.minimum(hi, -m), hi)
        if np.any(lo >= hi):
            i = int(np.argmax(lo >= hi))
            raise ConfigError(f"controller.constraints.preload: drive {i + 1}: min_force {m:g} N leaves no room "
                              f"within drive_force_max ({lo[i]:g} N >= {hi[i]:g} N)")
    return lo, hi


def build_constraints(ctrl: GPCConfig, cfg: ExperimentConfig, robot: SlidingStar,
                      reference: T.Trajectory) -> DriveConstraints | None:
    """Build the GPC's :class:`~gpcbench.control.DriveConstraints` from ``controller.constraints`` (or None)."""
    c = ctrl.constraints
    if c is None:
        return None
    start = np.asarray(reference.evaluate(0.0)[0], dtype=float).reshape(3)
    lo, hi = constraint_bounds(ctrl, robot, start)
    return DriveConstraints(
        n_act=4, nu=4 if ctrl.inputs == "drives" else 3, control_horizon=ctrl.nu,
        incremental=ctrl.variant == "incremental", dt=cfg.simulation.sample_time, lower=lo, upper=hi,
        rate=c.drive_force_rate_max, horizon=c.constraint_horizon,
        soft_weight=c.slack_weight if c.soft else None)


def _psd_policy(ctrl: PSDConfig, cfg: ExperimentConfig, robot: SlidingStar, reference: T.Trajectory) -> PSDPolicy:
    """Four PSD loops on the drives, optionally with the model's gravity feed-forward."""
    psd = PSDController(
        cfg.simulation.sample_time,
        gain=ctrl.gain,
        integral_time=ctrl.integral_time,
        derivative_time=ctrl.derivative_time,
        derivative_filter=ctrl.derivative_filter,
        max_force=cfg.simulation.safety.max_drive_force,
    )
    model = build_model(cfg, robot) if ctrl.gravity_feedforward else None
    return PSDPolicy(psd, robot, reference, model)


ControllerBuilder: TypeAlias = "Callable[[ControllerConfig, ExperimentConfig, SlidingStar, T.Trajectory], Policy]"

#: ``controller.type`` -> builder ``(section, experiment, nominal robot, reference) -> Policy``.
CONTROLLER_BUILDERS: dict[str, ControllerBuilder] = {
    "gpc": _gpc_policy,  # type: ignore[dict-item]
    "psd": _psd_policy,  # type: ignore[dict-item]
}


def build_policy(cfg: ExperimentConfig, robot: SlidingStar, reference: T.Trajectory) -> Policy:
    """Build the controller of ``cfg.controller`` behind the loop's ``step`` signature.

    Parameters
    ----------
    cfg : ExperimentConfig
        The experiment; ``controller.type`` selects the builder in :data:`CONTROLLER_BUILDERS`.
    robot : SlidingStar
        The nominal robot.
    reference : Trajectory
        The reference the policy previews (GPC) or follows (PSD).

    Returns
    -------
    GPCPolicy or PSDPolicy
        The adapter; its ``controller`` attribute is the :class:`GPCController` or
        :class:`PSDController`.
    """
    return CONTROLLER_BUILDERS[cfg.controller.type](cfg.controller, cfg, robot, reference)


def build_safety(cfg: ExperimentConfig) -> SafetyMonitor:
    """Build the safety monitor from ``simulation.safety`` and the robot's stroke."""
    s = cfg.simulation.safety
    return SafetyMonitor(
        SafetyLimits(
            max_drive_force=s.max_drive_force,
            position_limit=s.position_limit,
            rotation_limit=s.rotation_limit,
            stroke=cfg.robot.geometry.stroke,
            max_condition_number=s.max_condition_number,
            max_tracking_error=s.max_tracking_error,
            max_saturated_steps=s.max_saturated_steps,
        )
    )


def controller_label(cfg: ExperimentConfig) -> str:
    """Name the controller as metrics.json does: ``gpc-absolute``, ``gpc-incremental`` or ``psd``.

    Examples
    --------
    >>> from gpcbench.config import ExperimentConfig
    >>> controller_label(ExperimentConfig())
    'gpc-incremental'
    """
    ctrl = cfg.controller
    return f"gpc-{ctrl.variant}" if ctrl.type == "gpc" else "psd"


# --------------------------------------------------------------------------- the whole experiment
@dataclass
class Experiment:
    """Every numeric object of one closed-loop experiment (the arguments of :func:`~gpcbench.simulate.simulate`)."""

    robot: SlidingStar
    """The nominal robot (forward kinematics, the controller's model)."""
    plant: Plant
    """The simulated real robot, reset at its initial pose."""
    observer: Observer
    """State observer of [y, y', y''] (9,)."""
    policy: Policy
    """The controller behind the loop's ``step`` signature."""
    reference: T.Trajectory
    """Reference w(t)."""
    safety: SafetyMonitor
    """Command clipping and stop rules."""
    n_steps: int
    """Samples to run (logged)."""
    dt: float
    """Sample time [s]."""
    settle_steps: int = 0
    """Samples run before t = 0 holding the start pose (not logged)."""


def build_experiment(cfg: ExperimentConfig) -> Experiment:
    """Build and initialise everything :func:`gpcbench.simulate.simulate` needs.

    Parameters
    ----------
    cfg : ExperimentConfig
        A validated config.

    Returns
    -------
    Experiment
        The numeric objects; the plant is reset at the reference start plus
        ``simulation.initial_pose_offset``.

    Examples
    --------
    >>> from gpcbench.config import ExperimentConfig
    >>> exp = build_experiment(ExperimentConfig())
    >>> exp.n_steps, exp.dt, type(exp.policy).__name__
    (300, 0.02, 'GPCPolicy')
    """
    robot = build_robot(cfg)
    reference = build_trajectory(cfg.trajectory, cfg)
    plant = build_plant(cfg)
    start = np.asarray(reference.evaluate(0.0)[0], dtype=float).reshape(3)
    plant.reset(start + np.asarray(cfg.simulation.initial_pose_offset))
    dt = cfg.simulation.sample_time
    policy = build_policy(cfg, robot, reference)
    return Experiment(
        robot=robot,
        plant=plant,
        observer=build_observer(cfg, plant, policy.controller if isinstance(policy, GPCPolicy) else None),
        policy=policy,
        reference=reference,
        safety=build_safety(cfg),
        n_steps=int(round(cfg.total_time / dt)),
        dt=dt,
        settle_steps=int(round(cfg.simulation.settle_time / dt)),
    )
