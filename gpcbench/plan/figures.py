"""Figures of a planned trajectory, like the paper's Figs. 7-8 (matplotlib, Agg).

:func:`plot_differences` (Fig. 7): the planned position and rotation minus the end pose over
time [mm, mrad], and the normalised progress against the minimum-energy polynomial
10s³ − 15s⁴ + 6s⁵ (incremental, and absolute with the smooth arrival) or 3s² − 2s³ (absolute,
``arrival: paper``).
:func:`plot_path` (Fig. 8): the planned path in the x–z plane [mm] with start and end
marked, and the planned drive forces over time [N].

:func:`write_plan_figures` draws both from a plan directory's ``trajectory.csv`` and
``plan.json`` only (never from in-memory state), so any plan can be re-plotted.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from gpcbench._files import MAX_JSON_BYTES, read_text_bounded, replacing
from gpcbench.errors import RunLogError
from gpcbench.plan.progress import progress, reference_progress

__all__ = ["plot_differences", "plot_path", "plan_title", "write_plan_figures"]

_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


def _figure(**kwargs):
    from matplotlib.figure import Figure

    return Figure(layout="constrained", **kwargs)


def _fit_suptitle(fig, text: str) -> None:
    from gpcbench.report.style import fit_text  # the one text wrapping of every figure

    fit_text(fig, fig.suptitle(text, fontsize="medium"))


def plan_title(variant: str, order: int, schedule: str, dt: float) -> str:
    """Figure title naming the variant, the model order and the horizons."""
    schedule = schedule.replace(" -> ", " → ")
    return f"{variant} model (k = {order}), N: {schedule}, sample time {dt * 1e3:g} ms"


def plot_differences(t: ArrayLike, pos: ArrayLike, start: ArrayLike, end: ArrayLike,
                     duration: float, order: int, title: str = "",
                     miss: tuple[float, float] | None = None):
    """Differences to the end pose and normalised progress (paper Fig. 7).

    Parameters
    ----------
    t : (m,) array_like
        Sample times [s].
    pos : (m, 3) array_like
        Planned poses [m, m, rad].
    start, end : (3,) array_like
        Start and end pose [m, m, rad].
    duration : float > 0
        Planned motion time N_max δ [s]; normalises the time, s = t / duration.
    order : {2, 3}
        k of the reference polynomial (:attr:`~gpcbench.planning.result.PlanResult.reference_order`).
    title : str, optional
        Appended to the figure title.
    miss : (float, float), optional
        Terminal miss at N_max [mm, mrad], quoted in the first panel.

    Returns
    -------
    matplotlib.figure.Figure
        Three axes sharing t: x − x_end and z − z_end [mm]; ψ − ψ_end [mrad]; progress [-]
        of the position (along the start–end line) and of the rotation, with the reference
        polynomial dashed. A dotted line marks t = duration.
    """
    t = np.asarray(t, dtype=float)
    pos = np.asarray(pos, dtype=float)
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    diff = pos - end
    fig = _figure(figsize=(8.0, 8.0))
    ax_pos, ax_rot, ax_prog = fig.subplots(3, 1, sharex=True)
    ax_pos.plot(t, diff[:, 0] * 1e3, label="x − x_end", color=_COLORS[0])
    ax_pos.plot(t, diff[:, 1] * 1e3, label="z − z_end", color=_COLORS[1])
    ax_pos.set_ylabel("position difference [mm]")
    ax_rot.plot(t, diff[:, 2] * 1e3, label="ψ − ψ_end", color=_COLORS[2])
    ax_rot.set_ylabel("rotation difference [mrad]")

    s = t / duration
    ref = reference_progress(s, order)
    ref_name = "3s² − 2s³" if order == 2 else "10s³ − 15s⁴ + 6s⁵"
    ax_prog.plot(t, ref, "k--", lw=1.2, label=f"reference {ref_name}")
    for label, cols, color in (("position", slice(0, 2), _COLORS[0]),
                               ("rotation", slice(2, 3), _COLORS[2])):
        p = progress(pos[:, cols], start[cols], end[cols])
        if np.all(np.isfinite(p)):
            dev = float(np.max(np.abs(p - ref)))
            ax_prog.plot(t, p, color=color, label=f"{label} (max deviation {dev * 100:.2f} %)")
    ax_prog.set_ylabel("normalised progress [-]")
    ax_prog.set_xlabel("time t [s]")
    for ax in (ax_pos, ax_rot, ax_prog):
        ax.axvline(duration, color="0.5", ls=":", lw=1.0)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    ax_pos.set_title("planned pose minus end pose (dotted: end of the motion, N_max)")
    if miss is not None:
        ax_pos.text(0.99, 0.06, f"miss at N_max: {miss[0]:.2g} mm, {miss[1]:.2g} mrad",
                    transform=ax_pos.transAxes, ha="right", va="bottom", fontsize="small",
                    bbox={"boxstyle": "round", "fc": "white", "ec": "0.7"})
    _fit_suptitle(fig, "Planned differences" + (f": {title}" if title else ""))
    return fig


def plot_path(t: ArrayLike, pos: ArrayLike, forces: ArrayLike, start: ArrayLike,
              end: ArrayLike, *, workspace: ArrayLike | None = None,
              max_force: float | None = None, duration: float | None = None, title: str = "",
              steps: bool = False, obstacles: list[dict] | None = None, footprint: float = 0.0,
              clearance_min: float | None = None):
    """Planned path in the x–z plane and planned drive forces (paper Fig. 8), with obstacles.

    Parameters
    ----------
    t : (m,) array_like
        Sample times [s].
    pos : (m, 3) array_like
        Planned poses [m, m, rad].
    forces : (m, 4) array_like
        Planned drive forces F1..F4 [N].
    start, end : (3,) array_like
        Start and end pose [m, m, rad].
    workspace : (3,) array_like, optional
        Workspace half-widths [m, m, rad]; the |x|, |z| box is drawn dashed.
    max_force : float, optional
        Drive-force limit [N], quoted in the force panel's title.
    duration : float, optional
        End of the motion [s], marked by a dotted line on the forces.
    title : str, optional
        Appended to the figure title.
    steps : bool, optional
        Draw the forces as held over each sample (the absolute variant's zero-order hold)
        instead of linear between samples (the incremental variant's ramps).
    obstacles : list of dict, optional
        Obstacles as in the config (``{type: circle, center, radius}``,
        ``{type: box, center, size, angle}`` [m, rad]); drawn shaded, with the footprint
        circle at six instants and the clearance over time in a third panel.
    footprint : float, optional
        Footprint radius [m].
    clearance_min : float, optional
        Required clearance [m], drawn dashed in the clearance panel.

    Returns
    -------
    matplotlib.figure.Figure
        Left: z over x [mm], equal aspect, start (circle) and end (star) marked, the
        platform's orientation ψ drawn as short ticks along the path. Right: F1..F4 over t
        and, with obstacles, the footprint's clearance over t [mm].
    """
    t = np.asarray(t, dtype=float)
    pos = np.asarray(pos, dtype=float)
    forces = np.asarray(forces, dtype=float)
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    if obstacles:
        fig = _figure(figsize=(12.0, 7.0))
        grid = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.25))
        ax_path = fig.add_subplot(grid[:, 0])
        ax_force = fig.add_subplot(grid[0, 1])
        ax_clear = fig.add_subplot(grid[1, 1], sharex=ax_force)
    else:
        fig = _figure(figsize=(12.0, 5.2))
        ax_path, ax_force = fig.subplots(1, 2, width_ratios=(1.0, 1.25))
    x_mm, z_mm = pos[:, 0] * 1e3, pos[:, 1] * 1e3
    if obstacles:
        _draw_obstacles(ax_path, ax_clear, obstacles, t, pos, footprint, clearance_min, duration)
    ax_path.plot(x_mm, z_mm, color=_COLORS[0], lw=1.5, label="planned path", zorder=2)
    ax_path.plot(x_mm, z_mm, ".", color=_COLORS[0], ms=2.5, zorder=2)
    if workspace is not None:
        wx, wz = (float(w) * 1e3 for w in np.asarray(workspace, dtype=float)[:2])
        ax_path.plot([-wx, wx, wx, -wx, -wx], [-wz, -wz, wz, wz, -wz], color="0.5", ls="--",
                     lw=1.0, label="workspace")
    # Orientation ticks: a short segment along the platform's local x axis.
    span = float(np.ptp(np.concatenate([x_mm, z_mm]))) or 1.0
    tick = 0.05 * span
    for i in np.unique(np.linspace(0, len(t) - 1, 11).astype(int)):
        c, s = np.cos(pos[i, 2]), np.sin(pos[i, 2])
        ax_path.plot([x_mm[i] - tick * c, x_mm[i] + tick * c],
                     [z_mm[i] - tick * s, z_mm[i] + tick * s], color="0.3", lw=1.0, zorder=3)
    ax_path.plot(start[0] * 1e3, start[1] * 1e3, "o", color="tab:green", ms=9, zorder=4,
                 label=f"start ({start[0] * 1e3:.0f}, {start[1] * 1e3:.0f}) mm, "
                       f"ψ = {start[2] * 1e3:.0f} mrad")
    ax_path.plot(end[0] * 1e3, end[1] * 1e3, "*", color="tab:red", ms=14, zorder=4,
                 label=f"end ({end[0] * 1e3:.0f}, {end[1] * 1e3:.0f}) mm, "
                       f"ψ = {end[2] * 1e3:.0f} mrad")
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_xlabel("x [mm]")
    ax_path.set_ylabel("z [mm]")
    ax_path.set_title("planned path (ticks: platform orientation ψ)")
    ax_path.grid(True, alpha=0.3)
    ax_path.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), fontsize="small", ncols=2)

    for j in range(forces.shape[1]):
        ax_force.plot(t, forces[:, j], color=_COLORS[j % 4], label=f"F{j + 1}",
                      drawstyle="steps-post" if steps else "default")
    if duration is not None:
        ax_force.axvline(duration, color="0.5", ls=":", lw=1.0)
    peak = float(np.max(np.abs(forces)))
    limit = f" (limit {max_force:g} N)" if max_force is not None else ""
    ax_force.set_title(f"planned drive forces, max |F| = {peak:.1f} N{limit}")
    ax_force.set_xlabel("time t [s]")
    ax_force.set_ylabel("drive force [N]")
    ax_force.grid(True, alpha=0.3)
    ax_force.legend(loc="best", fontsize="small", ncols=2)
    _fit_suptitle(fig, "Planned trajectory" + (f": {title}" if title else ""))
    return fig


def _shape(ob: dict):
    """Build the planning obstacle of one config-style dict."""
    from gpcbench.planning import Box, Circle

    if ob["type"] == "circle":
        return Circle(ob["center"], ob["radius"])
    return Box(ob["center"], ob["size"], ob.get("angle", 0.0))


def _draw_obstacles(ax_path, ax_clear, obstacles: list[dict], t: np.ndarray, pos: np.ndarray,
                    footprint: float, clearance_min: float | None, duration: float | None) -> None:
    """Obstacles and footprints on the path axes; the clearance over time on `ax_clear`."""
    from matplotlib.patches import Circle as CirclePatch
    from matplotlib.patches import Polygon

    from gpcbench.planning import clearance

    shapes = [_shape(ob) for ob in obstacles]
    for k, (ob, shape) in enumerate(zip(obstacles, shapes, strict=True)):
        label = "obstacle" if k == 0 else None
        patch: CirclePatch | Polygon
        if ob["type"] == "circle":
            patch = CirclePatch(tuple(np.asarray(ob["center"]) * 1e3), ob["radius"] * 1e3, label=label)
        else:
            patch = Polygon(shape.corners() * 1e3, closed=True, label=label)
        patch.set(facecolor="0.55", edgecolor="0.2", alpha=0.8, zorder=1)
        ax_path.add_patch(patch)
        cx, cz = np.asarray(ob["center"]) * 1e3
        ax_path.annotate(str(k + 1), (cx, cz), ha="center", va="center", color="white", fontsize="small",
                         zorder=5)
    if footprint > 0:
        n_mov = int(np.searchsorted(t, duration)) + 1 if duration is not None else len(t)
        for j, i in enumerate(np.unique(np.linspace(0, n_mov - 1, 6).astype(int))):
            ax_path.add_patch(CirclePatch((pos[i, 0] * 1e3, pos[i, 1] * 1e3), footprint * 1e3, fill=False,
                                          ec="tab:purple", lw=0.8, ls="-", zorder=2,
                                          label=f"footprint ({footprint * 1e3:.0f} mm) at 6 instants"
                                          if j == 0 else None))
    c, _ = clearance(shapes, pos[:, :2], footprint)
    ax_clear.plot(t, c * 1e3, color="tab:purple", label="footprint clearance")
    if clearance_min is not None:
        ax_clear.axhline(clearance_min * 1e3, color="tab:red", ls="--", lw=1.0,
                         label=f"required {clearance_min * 1e3:g} mm")
    i = int(np.argmin(c))
    ax_clear.plot(t[i], c[i] * 1e3, "v", color="tab:red", ms=7, label=f"min {c[i] * 1e3:.2f} mm at {t[i]:.2f} s")
    ax_clear.set_ylim(bottom=0.0)
    ax_clear.set_xlabel("time t [s]")
    ax_clear.set_ylabel("clearance [mm]")
    ax_clear.set_title("clearance of the footprint from the nearest obstacle (samples)")
    ax_clear.grid(True, alpha=0.3)
    ax_clear.legend(loc="best", fontsize="small")


def write_plan_figures(plan_dir: str | Path, out: str | Path | None = None) -> list[Path]:
    """Draw ``differences.png`` and ``path.png`` (and SVGs) from a plan directory.

    Parameters
    ----------
    plan_dir : str or Path
        Directory holding ``trajectory.csv`` and ``plan.json`` (from ``gpcbench plan``).
    out : str or Path, optional
        Folder for the figures (default ``plan_dir / "figures"``).

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    RunLogError
        (a ``ValueError``) when ``trajectory.csv`` or ``plan.json`` is missing or unreadable.
    """
    from gpcbench.errors import ConfigError
    from gpcbench.trajectory import FileTrajectory

    plan_dir = Path(plan_dir)
    out = plan_dir / "figures" if out is None else Path(out)
    try:
        summary = json.loads(read_text_bounded(plan_dir / "plan.json", MAX_JSON_BYTES, "JSON", ConfigError))
        traj = FileTrajectory.from_csv(plan_dir / "trajectory.csv")
    except (OSError, json.JSONDecodeError, ConfigError) as exc:
        raise RunLogError(f"{plan_dir}: not a readable plan directory ({exc})") from None
    forces = np.column_stack([traj.extra[f"F{j}"] for j in range(1, 5)])
    start, end = np.asarray(summary["start"]), np.asarray(summary["end"])
    title = plan_title(summary["variant"], summary["model_order"],
                       summary["horizons"]["schedule"], summary["sample_time_s"])
    workspace = summary.get("path", {}).get("workspace")
    limits = summary.get("limits", {})
    out.mkdir(parents=True, exist_ok=True)
    written = []
    figs = {
        "differences": plot_differences(traj.t, traj.pos, start, end, summary["duration_s"],
                                        summary["progress"].get("reference_order", summary["model_order"]), title,
                                        miss=(summary["terminal"]["position_miss_mm"],
                                              summary["terminal"]["rotation_miss_mrad"])),
        "path": plot_path(traj.t, traj.pos, forces, start, end, workspace=workspace,
                          max_force=summary["effort"]["drive_force_limit_N"],
                          duration=summary["duration_s"], title=title,
                          steps=summary["variant"] == "absolute",
                          obstacles=limits.get("obstacle_shapes") or None,
                          footprint=(limits.get("footprint_radius_mm") or 0.0) * 1e-3,
                          clearance_min=(limits.get("clearance_mm") or 0.0) * 1e-3),
    }
    for name, fig in figs.items():
        for ext in ("png", "svg"):
            path = out / f"{name}.{ext}"
            with replacing(path) as tmp:
                fig.savefig(tmp, format=ext, dpi=130)
            written.append(path)
    return written
