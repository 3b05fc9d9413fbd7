"""``gpcbench plan``: config → quadratically-optimal plan → a complete plan directory.

:func:`run_plan` plans ``cfg.plan`` on the nominal robot (:func:`gpcbench.build.build_plan`,
paper §3.3) and writes, under a temporary name renamed when complete
(:mod:`gpcbench.log.rundir`),

``<out>/<UTC %Y%m%d-%H%M%S>_<name>-plan_<config-hash8>/``
    ``trajectory.csv``  t; x, z, psi; velocities; accelerations; q1..q4 [m]; F1..F4 [N]
    (:func:`gpcbench.trajectory.write_trajectory_csv`; usable as
    ``trajectory: {type: file, path: ...}``), the motion then ``plan.hold`` at rest;
    ``plan.mcap``  the planned samples on ``/reference``, ``/state``,
    ``/control/drive_force``, ``/controller/stats``, ``/tf``, ``/robot/scene``, ``/log``, with
    ``config.yaml`` attached;
    ``config.yaml``  the resolved config;
    ``plan.json``  the summary (:func:`plan_summary`);
    ``figures/``  differences and path figures (:mod:`gpcbench.plan.figures`, drawn from
    trajectory.csv and plan.json).
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpcbench.build import build_plan, build_robot, plan_limits
from gpcbench.config import ExperimentConfig
from gpcbench.control.gpc import SOLVE_STAGES
from gpcbench.errors import ConfigError, SimulationError
from gpcbench.log import RunLogger, rundir, scene, topics
from gpcbench.plan.progress import progress, reference_progress
from gpcbench.planning import PlanBlocked, PlanResult, clearance, drive_columns

__all__ = ["END_TOL_M", "END_TOL_RAD", "MONOTONE_TOL", "PlanRun", "plan_or_explain", "plan_summary", "run_plan"]

#: A plan that misses the end pose by more than this (0.1 mm, 0.1 mrad) is refused as blocked.
END_TOL_M, END_TOL_RAD = 1e-4, 1e-4
#: The duration search of a blocked plan: factors of the duration tried, and at most N_max.
_SEARCH_FACTORS = (1.25, 1.5, 2.0, 3.0, 4.0)

#: Progress counts as monotone when no sample falls back by more than this fraction of the
#: distance (2 µm on a 0.2 m move; the absolute plans fall back ~1e-9, the incremental ones
#: overshoot by ~1e-6 in their last samples).
MONOTONE_TOL = 1e-5


@dataclass
class PlanRun:
    """What :func:`run_plan` returns."""

    plan_dir: Path
    summary: dict
    result: PlanResult


#: The plan section suggested when a config has none.
PLAN_EXAMPLE = "plan: {start: [-0.08, -0.08, 0], end: [0.08, 0.08, 0.087], duration: 2.0}"

def _schedule_text(N: np.ndarray) -> str:
    """``"100 -> 12 (89 solves), then 12 (11 solves)"``-style description of the horizons."""
    if N.size == 1:
        return f"{int(N[0])} (one shot, applied open loop)"
    parts = []
    i = 0
    while i < N.size:
        j = i
        step = int(N[i + 1] - N[i]) if i + 1 < N.size else 0
        if step not in (0, -1):
            step = 0
        while j + 1 < N.size and int(N[j + 1] - N[j]) == step:
            j += 1
        count = j - i + 1
        if step == -1:
            parts.append(f"{int(N[i])} -> {int(N[j])} ({count} solves)")
        else:
            parts.append(f"{int(N[i])} ({count} solve{'s' if count > 1 else ''})")
        i = j + 1
    return ", then ".join(parts)


def _progress_stats(result: PlanResult) -> dict:
    """Maximum deviation from the reference polynomial and monotonicity, per coordinate set."""
    s = result.t / result.duration
    ref = reference_progress(s, result.reference_order)
    out: dict = {"reference": "3s^2 - 2s^3" if result.reference_order == 2 else "10s^3 - 15s^4 + 6s^5",
                 "reference_order": result.reference_order,
                 "normalised_time": "s = t / (N_max sample_time)"}
    for key, cols in (("position", slice(0, 2)), ("rotation", slice(2, 3))):
        p = progress(result.pos[:, cols], result.start[cols], result.end[cols])
        if np.all(np.isfinite(p)):
            out[f"{key}_max_deviation"] = float(np.max(np.abs(p - ref)))
            out[f"{key}_monotone"] = bool(np.min(np.diff(p)) >= -MONOTONE_TOL)
            out[f"{key}_min_step"] = float(np.min(np.diff(p)))
        else:  # no motion in this coordinate
            out[f"{key}_max_deviation"] = None
            out[f"{key}_monotone"] = None
            out[f"{key}_min_step"] = None
    return out


def _limits_summary(result: PlanResult, forces: np.ndarray) -> dict:
    """plan.json ``limits``: obstacles and the clearance of the path, drive limits and rates."""
    lim = result.limits
    rate = np.abs(np.diff(np.vstack([forces, result.hold_actuator]), axis=0)) / result.dt
    out: dict = {
        "drive_force_max_N": None if lim is None else lim.drive_force_max,
        "drive_force_rate_max_N_s": None if lim is None else lim.drive_force_rate_max,
        "drive_force_rate_peak_N_s": float(rate.max()),
        "obstacles": [] if lim is None else [ob.describe() for ob in lim.obstacles],
        "clearance_mm": None if lim is None else lim.clearance * 1e3,
        "footprint_radius_mm": None if lim is None else lim.footprint * 1e3,
        "min_clearance_mm": None,
    }
    if lim is not None and lim.obstacles:
        c, k = clearance(lim.obstacles, result.fine_pos[:, :2], lim.footprint)
        j = int(np.argmin(c))
        c_s, _ = clearance(lim.obstacles, result.pos[:, :2], lim.footprint)
        out.update({
            "min_clearance_mm": float(c[j] * 1e3),
            "min_clearance_at_s": float(result.fine_t[j]),
            "min_clearance_at_mm": (result.fine_pos[j, :2] * 1e3).tolist(),
            "min_clearance_obstacle": int(k[j]) + 1,
            "min_clearance_samples_mm": float(c_s.min() * 1e3),
            "checked_on": f"the integrator's {result.fine_t.size - 1} sub-steps "
                          f"({(result.fine_t.size - 1) // max(result.max_horizon, 1)} per sample)",
        })
    return out


def plan_summary(cfg: ExperimentConfig, result: PlanResult, wall_time_s: float) -> dict:
    """Return the plan.json summary of one plan.

    Parameters
    ----------
    cfg : ExperimentConfig
        The config (with a plan section) the plan came from.
    result : PlanResult
        The plan.
    wall_time_s : float
        Planning time [s].

    Returns
    -------
    dict
        JSON-ready: horizons, terminal miss [mm, mrad], drive forces [N], progress against
        10s³ − 15s⁴ + 6s⁵ (or 3s² − 2s³: absolute, ``arrival: paper``), workspace and stroke use,
        timing.
    """
    plan = cfg.plan
    assert plan is not None
    robot = build_robot(cfg)
    err = result.terminal_error
    forces = result.actuator
    limit = cfg.simulation.safety.max_drive_force
    ws = np.asarray(cfg.robot.geometry.workspace)
    q = np.array([robot.inverse_kinematics(p) for p in result.pos])
    cond = np.array([robot.condition_number(p) for p in result.pos])
    internal = np.array([robot.internal_force(p, f) for p, f in zip(result.pos, forces,
                                                                     strict=True)])
    solve_us = result.stage_times.sum(axis=1) * 1e6
    first_min = np.flatnonzero(result.horizons == result.min_horizon)
    return {
        "status": "completed",
        "name": cfg.name,
        "variant": result.variant,
        "model_order": result.order,
        "arrival": result.arrival,
        "shrinking": result.shrinking,
        "sample_time_s": result.dt,
        "max_horizon": result.max_horizon,
        "min_horizon": result.min_horizon,
        "duration_s": result.duration,
        "hold_s": plan.hold,
        "start": result.start.tolist(),
        "end": result.end.tolist(),
        "output_weight": plan.output_weight if isinstance(plan.output_weight, float)
        else list(plan.output_weight),
        "input_weight": plan.input_weight,
        "terminal": {
            "position_miss_mm": float(np.hypot(err[0], err[1]) * 1e3),
            "rotation_miss_mrad": float(abs(err[2]) * 1e3),
            "error_mm_mm_mrad": (err * 1e3).tolist(),
            "speed_mm_s": float(np.hypot(*result.vel[-1, :2]) * 1e3),
            "angular_speed_mrad_s": float(abs(result.vel[-1, 2]) * 1e3),
        },
        "effort": {
            "drive_force_max_N": float(np.max(np.abs(forces))),
            "drive_force_limit_N": float(limit),
            "within_limit": bool(np.max(np.abs(forces)) <= limit),
            "drive_force_rms_N": float(np.sqrt(np.mean(forces**2))),
            "internal_force_max_N": float(np.max(np.abs(internal))),
        },
        "progress": _progress_stats(result),
        "path": {
            "workspace": ws.tolist(),
            "inside_workspace": bool(np.all(np.abs(result.pos) <= ws + 1e-12)),
            "max_abs_mm_mm_mrad": (np.max(np.abs(result.pos), axis=0) * 1e3).tolist(),
            "max_abs_drive_position_mm": float(np.max(np.abs(q)) * 1e3),
            "within_stroke": bool(np.max(np.abs(q)) <= cfg.robot.geometry.stroke),
            "max_condition_number": float(np.max(cond)),
        },
        "limits": {**_limits_summary(result, forces),
                   "obstacle_shapes": [ob.model_dump(mode="json") for ob in plan.obstacles]},
        "horizons": {
            "schedule": _schedule_text(result.horizons),
            "min_horizon_from_step": int(first_min[0]) if first_min.size else None,
            "N": result.horizons.tolist(),
            "No": result.insensitivity.tolist(),
            "last_row": result.last_rows.tolist(),
        },
        "cost": {"first": float(result.cost[0]), "last": float(result.cost[-1])},
        "timing": {
            "plan_wall_time_s": float(wall_time_s),
            "solves": int(result.horizons.size),
            "solve_median_us": float(np.median(solve_us)),
            "solve_max_us": float(np.max(solve_us)),
        },
    }


#: The channels of plan.mcap: a plan has no measurement, estimate or tracking error.
PLAN_TOPICS = ("/reference", "/state", "/control/drive_force", "/controller/stats", "/tf", "/robot/scene", "/log")


def _outlines(result: PlanResult) -> list[np.ndarray]:
    """(m, 2) outline of every obstacle of the plan [m] (circles as 48-gons)."""
    out = []
    for ob in () if result.limits is None else result.limits.obstacles:
        corners = getattr(ob, "corners", None)
        if callable(corners):
            out.append(corners())
        else:
            a = np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False)
            radius = float(ob.radius)  # type: ignore[attr-defined]
            out.append(ob.centre + radius * np.column_stack([np.cos(a), np.sin(a)]))
    return out


def _write_mcap(path: Path, cfg: ExperimentConfig, result: PlanResult, samples: dict,
                extra: dict, run_meta: dict[str, str], config_yaml: str, summary: dict) -> None:
    """plan.mcap: the planned samples on the run topics (see the module docstring)."""
    robot = build_robot(cfg)
    geo = cfg.robot.geometry
    a, b = geo.guide_half_distance_x, geo.guide_half_distance_z
    limit = cfg.simulation.safety.max_drive_force
    t, pos, vel, acc, forces = (samples[k] for k in ("t", "pos", "vel", "acc", "actuator"))
    q = np.column_stack([extra[f"q{j}"] for j in range(1, 5)])
    with RunLogger(path, sample_time=result.dt, metadata=run_meta, topics=PLAN_TOPICS,
                   start_ns=summary["log_time_start_ns"],
                   attachments={"config.yaml": ("application/yaml", config_yaml.encode())}) as log:
        log.log_event(0, 2, f"plan {run_meta['run_id']}: {result.variant} model, "
                            f"horizons {summary['horizons']['schedule']}")
        for k in range(t.size):
            y, v, f = pos[k], vel[k], forces[k]
            tk = float(t[k])
            log.log("/reference", k, topics.reference(tk, y, v, acc[k]))
            log.log("/state", k, topics.state(tk, y, v, q[k], robot.drive_velocity(y, v)))
            log.log("/control/drive_force", k, topics.drive_force(
                tk, f, f, np.abs(f) > limit, robot.internal_force(y, f)))
            if k < result.horizons.size:
                st = result.stage_times[k]
                log.log("/controller/stats", k, topics.controller_stats(
                    tk, float(result.cost[k]), float(st.sum()), result.dt,
                    dict(zip(SOLVE_STAGES, st.tolist(), strict=True)), None))
            t_ns = log.log_time_ns(k)
            log.log("/tf", k, topics.transform(t_ns, y[0], y[1], y[2]))
            if k == 0:
                log.log("/robot/scene", k, scene.static_scene(t_ns, a, b, geo.arm_length,
                                                              geo.stroke, pos[:, :2],
                                                              obstacles=_outlines(result)))
            log.log("/robot/scene", k, topics.robot_scene(t_ns, q[k], a, b, f, limit, y[:2]))
            if k == summary["horizons"]["min_horizon_from_step"] and result.shrinking:
                log.log_event(k, 2, f"horizon reached N_min = {result.min_horizon} at "
                                    f"t = {tk:.2f} s; the end window stays at N_max")
        n = result.max_horizon
        term = summary["terminal"]
        log.log_event(n, 2, f"end of the planned motion at t = {n * result.dt:.2f} s: miss "
                            f"{term['position_miss_mm']:.3g} mm, {term['rotation_miss_mrad']:.3g} "
                            f"mrad; max drive force {summary['effort']['drive_force_max_N']:.1f} N")
        if not summary["effort"]["within_limit"]:
            log.log_event(n, 3, f"planned drive forces exceed {limit:g} N")
        if not summary["path"]["inside_workspace"]:
            log.log_event(n, 3, "the planned path leaves robot.geometry.workspace")


def _missed(result: PlanResult) -> bool:
    err = result.terminal_error
    return bool(np.hypot(err[0], err[1]) > END_TOL_M or abs(err[2]) > END_TOL_RAD)


def _try(cfg: ExperimentConfig, duration: float) -> PlanResult | PlanBlocked:
    assert cfg.plan is not None
    plan = cfg.plan.model_copy(update={"duration": duration, "max_horizon": None})
    trial = cfg.model_copy(update={"plan": plan})
    try:
        result = build_plan(trial)
    except PlanBlocked as exc:
        return exc
    if _missed(result):
        return PlanBlocked("the plan does not reach the end pose", kind="obstacle")
    return result


def plan_or_explain(cfg: ExperimentConfig) -> PlanResult:
    """Plan ``cfg.plan``; when no plan meets its limits, say why and the shortest duration that works.

    Raises
    ------
    SimulationError
        One line: the blocking obstacle (or workspace, or drive limits), and the shortest of
        the durations 1.25, 1.5, 2, 3, 4 × ``plan.duration`` (at most
        :data:`~gpcbench.config._base.MAX_PLAN_HORIZON` samples) that plans, or that
        none does.
    """
    from gpcbench.config._base import MAX_PLAN_HORIZON

    assert cfg.plan is not None
    dt = cfg.simulation.sample_time
    try:
        result = build_plan(cfg)
    except PlanBlocked as exc:
        blocked = exc
    else:
        if not _missed(result):
            return result
        err = result.terminal_error
        active = result.active_rows.sum(axis=0) if result.active_rows is not None else np.zeros(2)
        limits = plan_limits(cfg.plan, cfg.robot)
        k = int(np.argmax(active[:-2])) if active[:-2].size and active[:-2].max() > 0 else None
        what = (f"obstacle {k + 1} ({limits.obstacles[k].describe()})" if k is not None
                else "the drive limits" if active[-1] else "the workspace")
        blocked = PlanBlocked(f"{what} keeps the plan from the end pose: it misses it by "
                              f"{np.hypot(err[0], err[1]) * 1e3:.3g} mm, {abs(err[2]) * 1e3:.3g} mrad",
                              kind="obstacle" if k is not None else "drives", obstacle=k)
    message = f"plan.duration {cfg.plan.horizon(dt) * dt:g} s: {blocked}"
    if "no duration works" in str(blocked):
        raise SimulationError(message)
    n_max = cfg.plan.horizon(dt)
    for factor in _SEARCH_FACTORS:
        n = int(round(n_max * factor))
        if n > MAX_PLAN_HORIZON:
            break
        if isinstance(_try(cfg, n * dt), PlanResult):
            lo = int(round(n_max * (_SEARCH_FACTORS[_SEARCH_FACTORS.index(factor) - 1]
                                    if factor != _SEARCH_FACTORS[0] else 1.0)))
            while n - lo > max(1, n // 20):  # bisect to 5 %
                mid = (lo + n) // 2
                lo, n = (lo, mid) if isinstance(_try(cfg, mid * dt), PlanResult) else (mid, n)
            raise SimulationError(f"{message}; the shortest duration that plans is about {n * dt:g} s "
                                  f"(--set plan.duration={n * dt:g})")
    longest = min(MAX_PLAN_HORIZON, int(n_max * _SEARCH_FACTORS[-1])) * dt
    raise SimulationError(f"{message}; no duration up to {longest:g} s "
                          "plans (move the start, the end or the obstacle)")


def run_plan(cfg: ExperimentConfig, out: str | Path = "runs", *, name: str | None = None,
             argv: list[str] | None = None, figures: bool = True,
             on_stage: Callable[[str, int, int], None] | None = None) -> PlanRun:
    """Plan ``cfg.plan`` and write its plan directory.

    Parameters
    ----------
    cfg : ExperimentConfig
        Validated config with a ``plan`` section.
    out : str or Path
        Parent folder of the plan directory.
    name : str, optional
        Name used in the directory name (default ``cfg.name``).
    argv : list of str, optional
        Command line recorded in plan.json.
    figures : bool, optional
        Draw ``figures/`` (default True).
    on_stage : callable, optional
        ``on_stage(stage, done, total)`` as each stage starts (planning, writing, drawing) and
        with ``done == total`` at the end (a progress bar).

    Returns
    -------
    PlanRun
        The final directory, the plan.json summary and the plan.

    Raises
    ------
    ConfigError
        The config has no plan section, or ``out`` cannot be used.
    SimulationError
        The planning diverged, or no plan meets the obstacles and limits (one line naming
        what blocks it, :func:`plan_or_explain`); no directory is left behind.
    """
    if cfg.plan is None:
        raise ConfigError(f"the config has no plan section (add e.g. {PLAN_EXAMPLE})")
    from gpcbench.trajectory import write_trajectory_csv

    run_name = rundir.check_run_name(name or cfg.name)
    sha = cfg.sha256()
    base_name = f"{rundir.utc_stamp()}_{run_name}-plan_{sha[:8]}"
    temp = rundir.make_temp_dir(out)
    stages = ["planning", "writing trajectory.csv, plan.mcap", *(["drawing figures"] if figures else [])]

    def stage(i: int) -> None:
        if on_stage is not None:
            on_stage(stages[i] if i < len(stages) else "done", i, len(stages))

    try:
        stage(0)
        t0 = time.perf_counter()
        result = plan_or_explain(cfg)
        wall = time.perf_counter() - t0
        stage(1)
        samples = result.with_hold(cfg.plan.hold)
        extra = drive_columns(build_robot(cfg), samples["pos"], samples["actuator"])
        write_trajectory_csv(temp / "trajectory.csv", samples["t"], samples["pos"],
                             samples["vel"], samples["acc"], extra=extra)
        config_yaml = cfg.to_yaml()
        (temp / "config.yaml").write_text(config_yaml, encoding="utf-8")
        summary = plan_summary(cfg, result, wall)
        git = rundir.git_info()
        summary.update(
            run_id=base_name, config_sha256=sha, created_utc=rundir.utc_iso(),
            gpcbench_version=rundir.package_versions().get("gpcbench"), git=git,
            argv=list(argv) if argv is not None else None,
            # plan.mcap's log times start here, as a run's do (meta.json there).
            log_time_start_ns=time.time_ns(),
        )
        run_meta = {"run_id": base_name, "controller": f"plan-{result.variant}",
                    "config_sha256": sha, "git_commit": str(git["commit"]), "name": run_name,
                    "seed": str(cfg.simulation.seed),
                    "gpcbench_version": str(summary["gpcbench_version"])}
        _write_mcap(temp / "plan.mcap", cfg, result, samples, extra, run_meta, config_yaml,
                    summary)
        rundir.write_json(temp / "plan.json", summary)
        if figures:
            from gpcbench.plan.figures import write_plan_figures

            stage(2)
            write_plan_figures(temp, temp / "figures")
        stage(len(stages))
    except BaseException:
        shutil.rmtree(temp, ignore_errors=True)
        raise
    final = rundir.finalize(temp, out, base_name)
    return PlanRun(plan_dir=final, summary=summary, result=result)
