"""Cross-field checks of an experiment that need the numerics (robot kinematics, the reference).

The pydantic models check every field and the rules between fields that need no numerics
(horizons, durations). :func:`check_experiment` adds what needs the robot and the reference:
poses inside the workspace, drive positions within the stroke, no near-singular pose.
:func:`gpcbench.config.load_config` calls it, so a config that loads is one that can run.

A ``planned`` trajectory is not planned here (that takes about a second): its start and end
poses are checked; the run plans it and its safety logic watches the planned path.
"""

from __future__ import annotations

import numpy as np

from gpcbench.build import build_robot, build_trajectory
from gpcbench.config.models import ExperimentConfig, PlannedTrajectoryConfig
from gpcbench.robot import SlidingStar

__all__ = ["check_experiment"]

_NAMES = ("x", "z", "psi")
#: Display scale and unit of each pose component in messages.
_UNITS = ((1e3, "mm"), (1e3, "mm"), (180 / np.pi, "deg"))
#: Reference sampling period of the checks [s]; stroke and cond(J) are checked every 5th sample.
_CHECK_DT = 0.01


def check_experiment(cfg: ExperimentConfig) -> str | None:
    """Check the rules that need the robot and reference numerics.

    Checks that ``plan.start`` and ``plan.end`` (when there is a plan section) lie inside
    ``robot.geometry.workspace``, within the stroke and away from singular poses; that the
    reference (sampled every 10 ms) stays inside the workspace, that its drive positions stay
    within the stroke, that cond(J) stays below ``simulation.safety.max_condition_number``, and
    that the initial pose is inside the workspace.

    Parameters
    ----------
    cfg : ExperimentConfig
        A config that passed the model validation.

    Returns
    -------
    str or None
        A one-line problem naming the field, or None when every rule holds.

    Examples
    --------
    >>> from gpcbench.config import ExperimentConfig
    >>> check_experiment(ExperimentConfig()) is None
    True
    >>> cfg = ExperimentConfig.model_validate({"trajectory": {"type": "line", "end": [0.2, 0, 0]}})
    >>> print(check_experiment(cfg))
    trajectory: pose outside the workspace at t = 1.24 s: |x| = 120.62 mm > robot.geometry.workspace 120.00 mm
    """
    robot = build_robot(cfg)
    ws = np.asarray(cfg.robot.geometry.workspace)
    if cfg.plan is not None:
        for field in ("start", "end"):
            problem = _check_pose(cfg, robot, np.asarray(getattr(cfg.plan, field), dtype=float))
            if problem:
                return f"plan.{field}: {problem}"
    if isinstance(cfg.trajectory, PlannedTrajectoryConfig) and cfg.plan is not None:
        # The planned reference starts at rest at plan.start.
        return _check_start(cfg, np.asarray(cfg.plan.start, dtype=float))
    try:
        reference = build_trajectory(cfg.trajectory, cfg)
    except (ValueError, OSError) as exc:
        return f"trajectory: {exc}"
    t = np.arange(0.0, cfg.total_time + 1e-9, _CHECK_DT)
    pos = np.atleast_2d(reference.evaluate(t)[0])
    if not np.all(np.isfinite(pos)):
        return "trajectory: the reference has non-finite values"
    over = np.abs(pos) > ws + 1e-12
    if over.any():
        i, j = np.argwhere(over)[0]
        scale, unit = _UNITS[j]
        return (
            f"trajectory: pose outside the workspace at t = {t[i]:.2f} s: |{_NAMES[j]}| = "
            f"{abs(pos[i, j]) * scale:.2f} {unit} > robot.geometry.workspace {ws[j] * scale:.2f} {unit}"
        )
    problem = _check_start(cfg, pos[0])
    if problem:
        return problem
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


def _check_start(cfg: ExperimentConfig, reference_start: np.ndarray) -> str | None:
    """Is the plant's initial pose (reference start + offset) inside the workspace."""
    start = reference_start + np.asarray(cfg.simulation.initial_pose_offset)
    if np.any(np.abs(start) > np.asarray(cfg.robot.geometry.workspace) + 1e-12):
        return "simulation.initial_pose_offset: the initial pose lies outside robot.geometry.workspace"
    return None


def _check_pose(cfg: ExperimentConfig, robot: SlidingStar, pose: np.ndarray) -> str | None:
    """Workspace, stroke and cond(J) of one pose (3,) [m, m, rad]; a problem or None."""
    ws = np.asarray(cfg.robot.geometry.workspace)
    over = np.abs(pose) > ws + 1e-12
    if over.any():
        j = int(np.argmax(over))
        scale, unit = _UNITS[j]
        return (
            f"pose outside the workspace: |{_NAMES[j]}| = {abs(pose[j]) * scale:.2f} {unit} > "
            f"robot.geometry.workspace {ws[j] * scale:.2f} {unit}"
        )
    q = robot.inverse_kinematics(pose)
    stroke = cfg.robot.geometry.stroke
    if np.max(np.abs(q)) > stroke:
        j = int(np.argmax(np.abs(q)))
        return (
            f"drive {j + 1} outside its stroke (|q| = {abs(q[j]) * 1e3:.1f} mm > "
            f"robot.geometry.stroke {stroke * 1e3:.1f} mm)"
        )
    cond = robot.condition_number(pose)
    if cond > cfg.simulation.safety.max_condition_number:
        return f"near-singular pose (cond J = {cond:.3g})"
    return None
