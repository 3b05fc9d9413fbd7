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

from gpcbench.build import build_plant_robot, build_robot, build_trajectory, constraint_bounds
from gpcbench.config.models import ExperimentConfig, GPCConfig, PlannedTrajectoryConfig
from gpcbench.errors import ConfigError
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
    if isinstance(cfg.controller, GPCConfig) and cfg.controller.constraints is not None:
        return _check_static_load(cfg, cfg.controller, t[::5], pos[::5])
    return None


def _pose_text(pose: np.ndarray) -> str:
    return ", ".join(f"{n} = {v * s:.1f} {u}" for n, v, (s, u) in zip(_NAMES, pose, _UNITS, strict=True))


def _check_static_load(cfg: ExperimentConfig, ctrl: GPCConfig, t: np.ndarray, pos: np.ndarray) -> str | None:
    """Can the force bounds hold the true static gravity load at every sampled reference pose.

    Drive inputs: F = F_g + α n over the null-space direction n (one scalar α, an interval
    test); generalized inputs: the minimum-norm distribution F_g itself (no internal force).
    """
    c = ctrl.constraints
    assert c is not None
    robot = build_plant_robot(cfg)
    try:
        lo, hi = constraint_bounds(ctrl, robot, pos[0])
    except ConfigError as exc:
        return str(exc)
    n = robot.null_space(pos[0])
    free = ctrl.inputs == "drives"
    for tk, pose in zip(t, pos, strict=True):
        f_g = robot.gravity_drive_forces(pose)
        if free:  # lo <= f_g + α n <= hi, n has no zero entry
            a, b = (lo - f_g) / n, (hi - f_g) / n
            ok = float(np.max(np.minimum(a, b))) <= float(np.min(np.maximum(a, b)))
        else:
            ok = bool(np.all(f_g >= lo) and np.all(f_g <= hi))
        if ok:
            continue
        where = f"the static gravity load at the reference pose ({_pose_text(pose)}), t = {tk:.2f} s"
        if isinstance(c.drive_force_max, float) and c.preload is None:
            # Smallest max |F_i| that holds the pose (α = 0 without a null space).
            alphas = np.concatenate([(s * c.drive_force_max - f_g) / n for s in (-1, 1)]) if free else [0.0]
            alphas = np.concatenate([alphas, _minmax_breaks(f_g, n)]) if free else alphas
            need = min(float(np.max(np.abs(f_g + al * n))) for al in alphas)
            return (f"controller.constraints.drive_force_max: {c.drive_force_max:g} N is below {where}: "
                    f"holding it needs {need:.2f} N on some drive")
        return (f"controller.constraints: the drive-force bounds {np.round(lo, 2).tolist()} .. "
                f"{np.round(hi, 2).tolist()} N (preload included) cannot hold {where} "
                f"(minimum-norm gravity forces {np.round(f_g, 2).tolist()} N"
                f"{'' if free else '; generalized inputs have no internal force'})")
    return None


def _minmax_breaks(f: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Candidate α of min_α max_i |f_i + α n_i|: where two entries meet in magnitude."""
    out = [0.0]
    for i in range(4):
        for j in range(i + 1, 4):
            for s in (1.0, -1.0):  # f_i + α n_i = ±(f_j + α n_j)
                den = n[i] - s * n[j]
                if abs(den) > 1e-12:
                    out.append((s * f[j] - f[i]) / den)
    return np.asarray(out)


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
