"""Config -> numeric objects, in one place.

The numerics modules take arrays and plain parameters and never see a config;
this module is where an :class:`~gpcbench.config.ExperimentConfig` becomes a
robot, a plant, an observer, a policy, a reference and a safety monitor. It
also holds the cross-field checks that need those numerics (is the reference
inside the workspace, within the drive strokes, away from singular poses).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpcbench import config as C
from gpcbench.robot import RobotParameters, SlidingStar
from gpcbench.safety import SafetyLimits, SafetyMonitor


def robot_parameters(robot: C.RobotConfig) -> RobotParameters:
    """Nominal robot parameters from the ``robot`` section."""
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


def build_robot(cfg: C.ExperimentConfig) -> SlidingStar:
    """The nominal robot (the controller's model and the forward kinematics)."""
    return SlidingStar(robot_parameters(cfg.robot))


def build_plant_robot(cfg: C.ExperimentConfig) -> SlidingStar:
    """The true robot: nominal masses scaled by (1 + mass_error) plus the payload."""
    nominal = robot_parameters(cfg.robot)
    scale = 1.0 + cfg.plant.mass_error
    true = dataclasses.replace(
        nominal,
        platform_mass=scale * nominal.platform_mass + cfg.plant.payload_mass,
        platform_inertia=scale * nominal.platform_inertia + cfg.plant.payload_inertia,
        carriage_mass=scale * nominal.carriage_mass,
    )
    return SlidingStar(true)


def build_plant(cfg: C.ExperimentConfig):
    """The simulated plant, reset at the reference start plus the configured offset."""
    from gpcbench.plant import DriveParameters, EncoderParameters, FrictionParameters, Plant

    pl = cfg.plant
    plant = Plant(
        build_plant_robot(cfg),
        cfg.simulation.sample_time,
        friction=FrictionParameters(**pl.friction.model_dump()),
        encoders=EncoderParameters(
            counts_per_rev=pl.encoders.counts_per_rev,
            zero_offsets=pl.encoders.zero_offsets,
            noise=pl.encoders.noise,
        ),
        drives=DriveParameters(max_force=cfg.robot.drives.max_force, current_lag=pl.current_lag),
        external_force=tuple(pl.external_force),
        integrator=pl.integrator.method,
        substeps=pl.integrator.substeps,
        seed=cfg.simulation.seed,
    )
    return plant


def build_trajectory(traj: C.TrajectoryConfig, cfg: C.ExperimentConfig | None = None):
    """Reference trajectory object from the ``trajectory`` section.

    ``cfg`` (the whole experiment) is needed for the type ``planned``: the trajectory is then
    planned from ``cfg.plan`` (:func:`build_plan`) and returned as a
    :class:`~gpcbench.trajectory.FileTrajectory` with the same samples and columns as the
    trajectory.csv that ``gpcbench plan`` writes (motion, then ``plan.hold`` at rest).
    """
    from gpcbench import trajectory as T

    if isinstance(traj, C.SCurveConfig):
        return T.SCurve(
            duration=traj.duration,
            amplitude=traj.amplitude,
            z_start=traj.z_start,
            height=traj.height,
            x_center=traj.x_center,
            rotation_amplitude=traj.rotation_amplitude,
        )
    if isinstance(traj, C.LineConfig):
        return T.Line(start=traj.start, end=traj.end, duration=traj.duration)
    if isinstance(traj, C.PointConfig):
        return T.Point(start=traj.start, target=traj.target, duration=traj.duration)
    if isinstance(traj, C.CircleConfig):
        return T.Circle(
            center=traj.center,
            radius=traj.radius,
            revolutions=traj.revolutions,
            start_angle=traj.start_angle,
            rotation_amplitude=traj.rotation_amplitude,
            duration=traj.duration,
        )
    if isinstance(traj, C.FileTrajectoryConfig):
        return T.FileTrajectory.from_csv(traj.path)
    if isinstance(traj, C.PlannedTrajectoryConfig):
        from gpcbench.errors import ConfigError
        from gpcbench.planning import drive_columns

        if cfg is None or cfg.plan is None:
            raise ConfigError(
                "trajectory type 'planned' needs the experiment config with a plan section"
            )
        plan = build_plan(cfg)
        s = plan.with_hold(cfg.plan.hold)
        return T.FileTrajectory(s["t"], s["pos"], s["vel"], s["acc"], hold=traj.hold,
                                extra=drive_columns(build_robot(cfg), s["pos"], s["actuator"]),
                                source="plan")
    raise TypeError(f"unknown trajectory config {type(traj).__name__}")  # pragma: no cover


#: RK4 sub-steps per sample when the planner simulates the nominal robot.
PLAN_SUBSTEPS = 10


@functools.lru_cache(maxsize=8)
def _plan_cached(plan: C.PlanConfig, robot_cfg: C.RobotConfig, sample_time: float):
    from gpcbench.control.model import RobotModel
    from gpcbench.planning import plan_trajectory, robot_dynamics

    robot = SlidingStar(robot_parameters(robot_cfg))
    # The nominal robot: the plan knows nothing of the plant's mismatch.
    model = RobotModel(robot, inputs="drives", gravity_scale=1.0)
    qy = np.array(plan.output_weight, dtype=float)
    return plan_trajectory(
        model, plan.start, plan.end, sample_time, plan.horizon(sample_time), plan.min_horizon,
        variant=plan.variant, shrinking=plan.shrinking, output_weight=qy,
        input_weight=plan.input_weight, dynamics=robot_dynamics(robot, model),
        substeps=PLAN_SUBSTEPS,
    )


def build_plan(cfg: C.ExperimentConfig):
    """Plan ``cfg.plan`` on the nominal robot at ``cfg.simulation.sample_time``.

    Returns a :class:`~gpcbench.planning.PlanResult` (read-only arrays). Results are cached
    per (plan, robot, sample time), so validating a config and then running it plans once.
    """
    from gpcbench.errors import ConfigError

    if cfg.plan is None:
        raise ConfigError("no plan section")
    return _plan_cached(cfg.plan, cfg.robot, float(cfg.simulation.sample_time))


def build_model(cfg: C.ExperimentConfig, robot: SlidingStar):
    """The controller's model of the robot (nominal robot, scaled gravity)."""
    from gpcbench.control.model import RobotModel

    ctrl = cfg.controller
    inputs = ctrl.inputs if isinstance(ctrl, C.GPCConfig) else "drives"
    return RobotModel(
        robot,
        inputs=inputs,
        gravity_scale=1.0 + cfg.plant.gravity_model_error,
        gravity_feedforward=ctrl.gravity_feedforward,
    )


def build_observer(cfg: C.ExperimentConfig):
    """Kalman observer of [y, y', y''] from the forward-kinematics pose."""
    from gpcbench.control.observer import KalmanObserver

    obs = cfg.controller.observer
    return KalmanObserver(
        3,
        cfg.simulation.sample_time,
        measurement_std=np.array([obs.measurement_std, obs.measurement_std, obs.rotation_measurement_std]),
        jerk_std=np.array([obs.jerk_std, obs.jerk_std, obs.rotation_jerk_std]),
    )


def build_policy(cfg: C.ExperimentConfig, robot: SlidingStar, reference):
    """GPC or PSD policy behind the loop's ``step`` signature."""
    from gpcbench.policy import GPCPolicy, PSDPolicy

    ctrl = cfg.controller
    dt = cfg.simulation.sample_time
    model = build_model(cfg, robot)
    if isinstance(ctrl, C.GPCConfig):
        from gpcbench.control.gpc import GPCController

        weights = ctrl.input_weight
        if isinstance(weights, list) and len(weights) == 1:
            weights = weights[0]
        qu = np.array(weights, dtype=float)
        qy = np.array(ctrl.output_weight, dtype=float)
        gpc = GPCController(
            model,
            dt,
            prediction_horizon=ctrl.prediction_horizon,
            control_horizon=ctrl.nu,
            insensitivity_horizon=ctrl.insensitivity_horizon,
            output_weight=qy,
            input_weight=qu,
            variant=ctrl.variant,
            linearization=ctrl.linearization,
            discretization=ctrl.discretization.method,
            series_order=ctrl.discretization.order,
            kappa=ctrl.kappa,
        )
        return GPCPolicy(gpc, reference, dt)
    from gpcbench.control.psd import PSDController

    psd = PSDController(
        dt,
        gain=ctrl.gain,
        integral_time=ctrl.integral_time,
        derivative_time=ctrl.derivative_time,
        derivative_filter=ctrl.derivative_filter,
        max_force=cfg.simulation.safety.max_drive_force,
    )
    return PSDPolicy(psd, robot, reference, model if ctrl.gravity_feedforward else None)


def build_safety(cfg: C.ExperimentConfig) -> SafetyMonitor:
    """Safety monitor from ``simulation.safety`` and the robot's stroke."""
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


def controller_label(cfg: C.ExperimentConfig) -> str:
    """``gpc-absolute``, ``gpc-incremental`` or ``psd``."""
    ctrl = cfg.controller
    return f"gpc-{ctrl.variant}" if isinstance(ctrl, C.GPCConfig) else "psd"


@dataclass
class Experiment:
    """Every numeric object of one closed-loop experiment."""

    robot: SlidingStar
    plant: Any
    observer: Any
    policy: Any
    reference: Any
    safety: SafetyMonitor
    n_steps: int
    dt: float
    settle_steps: int = 0


def build_experiment(cfg: C.ExperimentConfig) -> Experiment:
    """Build and initialise everything :func:`gpcbench.simulate.simulate` needs."""
    robot = build_robot(cfg)
    reference = build_trajectory(cfg.trajectory, cfg)
    plant = build_plant(cfg)
    start = np.asarray(reference.evaluate(0.0)[0], dtype=float).reshape(3)
    plant.reset(start + np.asarray(cfg.simulation.initial_pose_offset))
    dt = cfg.simulation.sample_time
    return Experiment(
        robot=robot,
        plant=plant,
        observer=build_observer(cfg),
        policy=build_policy(cfg, robot, reference),
        reference=reference,
        safety=build_safety(cfg),
        n_steps=int(round(cfg.total_time / dt)),
        dt=dt,
        settle_steps=int(round(cfg.simulation.settle_time / dt)),
    )


def check_experiment(cfg: C.ExperimentConfig) -> str | None:
    """Cross-field rules needing the numerics; a problem message or None.

    Checks that ``plan.start`` and ``plan.end`` (when there is a plan section) lie inside
    ``robot.geometry.workspace``, within the stroke and away from singular poses; that the
    reference (sampled every 10 ms; a ``planned`` one is planned here) stays inside
    ``robot.geometry.workspace``, that its drive positions stay within the
    stroke, that cond(J) stays below the safety limit, and that the initial
    pose is inside the workspace.
    """
    from gpcbench.errors import SimulationError

    robot = build_robot(cfg)
    ws = np.asarray(cfg.robot.geometry.workspace)
    if cfg.plan is not None:
        for field in ("start", "end"):
            pose = np.asarray(getattr(cfg.plan, field), dtype=float)
            over = np.abs(pose) > ws + 1e-12
            if over.any():
                j = int(np.argmax(over))
                scale, unit = ((1e3, "mm"), (1e3, "mm"), (180 / np.pi, "deg"))[j]
                return (
                    f"plan.{field}: pose outside the workspace: |{('x', 'z', 'psi')[j]}| = "
                    f"{abs(pose[j]) * scale:.2f} {unit} > robot.geometry.workspace "
                    f"{ws[j] * scale:.2f} {unit}"
                )
            q = robot.inverse_kinematics(pose)
            stroke = cfg.robot.geometry.stroke
            if np.max(np.abs(q)) > stroke:
                j = int(np.argmax(np.abs(q)))
                return (
                    f"plan.{field}: drive {j + 1} outside its stroke (|q| = "
                    f"{abs(q[j]) * 1e3:.1f} mm > robot.geometry.stroke {stroke * 1e3:.1f} mm)"
                )
            cond = robot.condition_number(pose)
            if cond > cfg.simulation.safety.max_condition_number:
                return f"plan.{field}: near-singular pose (cond J = {cond:.3g})"
    try:
        reference = build_trajectory(cfg.trajectory, cfg)
    except (ValueError, OSError) as exc:
        return f"trajectory: {exc}"
    except SimulationError as exc:
        return f"plan: planning failed: {exc}"
    t = np.arange(0.0, cfg.total_time + 1e-9, 0.01)
    pos, _, _ = reference.evaluate(t)
    pos = np.atleast_2d(pos)
    if not np.all(np.isfinite(pos)):
        return "trajectory: the reference has non-finite values"
    names = ("x", "z", "psi")
    units = ((1e3, "mm"), (1e3, "mm"), (180 / np.pi, "deg"))
    over = np.abs(pos) > ws + 1e-12
    if over.any():
        i, j = np.argwhere(over)[0]
        scale, unit = units[j]
        return (
            f"trajectory: pose outside the workspace at t = {t[i]:.2f} s: |{names[j]}| = "
            f"{abs(pos[i, j]) * scale:.2f} {unit} > robot.geometry.workspace {ws[j] * scale:.2f} {unit}"
        )
    start = pos[0] + np.asarray(cfg.simulation.initial_pose_offset)
    if np.any(np.abs(start) > ws + 1e-12):
        return "simulation.initial_pose_offset: the initial pose lies outside robot.geometry.workspace"
    stroke = cfg.robot.geometry.stroke
    for i in range(0, len(t), 5):
        q = robot.inverse_kinematics(pos[i])
        if np.max(np.abs(q)) > stroke:
            j = int(np.argmax(np.abs(q)))
            return (
                f"trajectory: drive {j + 1} leaves its stroke at t = {t[i]:.2f} s "
                f"(|q| = {abs(q[j]) * 1e3:.1f} mm > robot.geometry.stroke {stroke * 1e3:.1f} mm)"
            )
        cond = robot.condition_number(pos[i])
        if cond > cfg.simulation.safety.max_condition_number:
            return f"trajectory: near-singular pose at t = {t[i]:.2f} s (cond J = {cond:.3g})"
    return None
