"""The paper's Fig. 5/6 layout of one or several runs: path, tracking errors, rotation, drive and internal forces.

One run is drawn in detail (signed errors, each drive in its own colour); several runs are
overlaid on shared axes, one colour per run, errors as magnitudes on log scales so that a
steady-state offset and an error converging to zero are told apart at a glance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from gpcbench.report.data import RunRecord, constraint_bounds
from gpcbench.report.style import (
    _REF_STYLE,
    DRIVE_COLORS,
    _angle_unit,
    _clip_transient,
    _color,
    _envelope,
    _figure_legend,
    _length_unit,
    _linestyle,
    _log_floor,
    _min_span,
    _overlay_width,
    _peaks,
    _run_title,
    _same_reference,
    _shade_steady_state,
    _suptitle,
    _time_axes,
    _title,
)


def overview_figure(runs: Sequence[RunRecord]) -> Figure:
    """Draw the paper's Fig. 5/6 layout for one run, or an overlay of several.

    Left column: the x–z path against the reference [mm], the position error, the desired
    rotation ψ_ref [mrad] and the rotation error; right column: the four drive forces [N] and
    the internal (null-space) force.

    Parameters
    ----------
    runs : sequence of RunRecord
        One run (detailed: signed e_x, e_z, e_ψ, each drive its own colour, the saturation
        limit when the forces come near it) or several (one colour per run, |e| and |e_ψ| on
        log scales, a figure legend naming controller and parameters).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not runs:
        raise ValueError("overview_figure needs at least one run")
    single = len(runs) == 1
    differences = not single and forces_coincide(runs)
    fig = Figure(figsize=(12.5, 10.5) if single else (12.5, 11.0), layout="constrained")
    outer = fig.add_gridspec(1, 2, wspace=0.06)
    left = outer[0].subgridspec(4, 1, height_ratios=[2.2, 1, 1, 1])
    right = outer[1].subgridspec(6 if differences else 5, 1)
    ax_path = fig.add_subplot(left[0], label="path")
    ax_pos = fig.add_subplot(left[1], label="position_error")
    ax_rot = fig.add_subplot(left[2], sharex=ax_pos, label="rotation")
    ax_erot = fig.add_subplot(left[3], sharex=ax_pos, label="rotation_error")
    first = 1 if differences else 0
    drives = [fig.add_subplot(right[first + i], sharex=ax_pos, label=f"drive{i + 1}") for i in range(4)]
    ax_int = fig.add_subplot(right[first + 4], sharex=ax_pos, label="internal_force")

    _draw_path(ax_path, runs)
    _draw_position_error(ax_pos, runs)
    _draw_rotation(ax_rot, runs)
    _draw_rotation_error(ax_erot, runs)
    if differences:
        ax_forces = fig.add_subplot(right[0], sharex=ax_pos, label="drive_forces")
        _draw_drive_differences(ax_forces, drives, runs)
        drives = [ax_forces, *drives]
    else:
        _draw_drive_forces(drives, runs)
    _draw_internal_force(ax_int, runs)
    _time_axes([ax_pos, ax_rot, ax_erot], runs)
    _time_axes([*drives, ax_int], runs)
    _suptitle(fig, _run_title(runs))
    if not single:
        _figure_legend(fig, runs)
    return fig


#: The path panel magnifies the deviation from the reference when the largest deviation is below
#: this fraction of the path's extent: at the panel's scale the paths would lie on the reference.
PATH_COINCIDE = 0.02
#: ... so that the largest magnified deviation is about this fraction of the extent.
PATH_DEVIATION_SHOWN = 0.1


def path_magnification(runs: Sequence[RunRecord]) -> int:
    """Factor by which the path panel magnifies each run's deviation from its reference.

    1 when some run's path visibly leaves the reference; else a 1-2-5 number that draws the
    largest deviation at about :data:`PATH_DEVIATION_SHOWN` of the path's extent.

    Parameters
    ----------
    runs : sequence of RunRecord

    Returns
    -------
    int
        ≥ 1.
    """
    extent = max(float(np.ptp(r.ref[:, :2], axis=0).max()) for r in runs)
    deviation = max(float(np.nanmax(np.hypot(*(r.pose[:, :2] - r.ref[:, :2]).T), initial=0.0)) for r in runs)
    if not (extent > 0 and 0 < deviation < PATH_COINCIDE * extent):
        return 1
    target = PATH_DEVIATION_SHOWN * extent / deviation
    decade = 10 ** math.floor(math.log10(target))
    return int(max(m * decade for m in (1, 2, 5) if m * decade <= target))


def _draw_path(ax: Axes, runs: Sequence[RunRecord]) -> None:
    single = len(runs) == 1
    shared = _same_reference(runs)
    k = path_magnification(runs)
    for i, run in enumerate(runs):
        if i == 0 or not shared:
            ax.plot(run.ref[:, 0] * 1e3, run.ref[:, 1] * 1e3, **_REF_STYLE,
                    label="reference" if i == 0 else None)
    for i, run in enumerate(runs):
        shown = (run.ref[:, :2] + k * (run.pose[:, :2] - run.ref[:, :2])) * 1e3
        ax.plot(shown[:, 0], shown[:, 1], color=_color(runs, i), ls=_linestyle(runs, i),
                lw=1.3 if single else _overlay_width(i, len(runs)),
                label=("true pose" if k == 1 else f"true pose, deviation ×{k}") if single else None)
    ref = runs[0].ref * 1e3
    ax.plot(ref[0, 0], ref[0, 1], "o", color="k", ms=5, label="start")
    completed = all(r.status == "completed" for r in runs)
    ax.plot(ref[-1, 0], ref[-1, 1], "s", color="k", ms=5, mfc="none",
            label="end" if completed else "end of the log")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("z [mm]")
    _title(ax, "platform path in the x–z plane" + ("" if k == 1 else f"; deviation from the reference ×{k}"))
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.legend(loc="best", fontsize=8)


def _draw_position_error(ax: Axes, runs: Sequence[RunRecord]) -> None:
    peak, late = _peaks(runs, lambda r: r.position_error)
    if len(runs) == 1:
        run = runs[0]
        unit, scale = _length_unit(late or peak)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.plot(*_envelope(run.t, run.error[:, 0] * scale), color="#1f77b4", lw=0.9, label="e$_x$")
        ax.plot(*_envelope(run.t, run.error[:, 1] * scale), color="#ff7f0e", lw=0.9, label="e$_z$")
        ax.plot(*_envelope(run.t, run.position_error * scale), color="k", lw=1.4, label="|e|")
        _shade_steady_state(ax, runs, label=True)
        _clip_transient(ax, peak, late, scale, "length")
        # Headroom for a one-row legend above the curves.
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + 0.3 * (hi - lo))
        ax.legend(loc="upper right", fontsize=8, ncol=4, borderaxespad=0.3)
        _title(ax, "position error (reference − true)")
    else:
        unit, scale = _length_unit(late or peak)
        for i, run in enumerate(runs):
            ax.plot(*_envelope(run.t, run.position_error * scale), color=_color(runs, i), ls=_linestyle(runs, i),
                    lw=1.1)
        ax.set_yscale("log")
        _shade_steady_state(ax, runs, label=True)
        _clip_transient(ax, peak, late, scale, "length", log=True)
        _log_floor(ax, runs, lambda r: r.position_error, scale)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=8)
        _title(ax, "position error |e| (log scale)")
    ax.set_ylabel(f"position error [{unit}]")


def _draw_rotation(ax: Axes, runs: Sequence[RunRecord]) -> None:
    shared = _same_reference(runs)
    for i, run in enumerate(runs):
        if i == 0 or not shared:
            color = "k" if shared else _color(runs, i)
            ax.plot(*_envelope(run.t, run.ref[:, 2] * 1e3), color=color, ls=_linestyle(runs, i), lw=1.3)
    ax.set_ylabel("ψ$_{ref}$ [mrad]")
    _title(ax, "desired rotation")


def _draw_rotation_error(ax: Axes, runs: Sequence[RunRecord]) -> None:
    peak, late = _peaks(runs, lambda r: r.error[:, 2])
    if len(runs) == 1:
        run = runs[0]
        unit, scale = _angle_unit(late or peak)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.plot(*_envelope(run.t, run.error[:, 2] * scale), color="k", lw=1.2, label="e$_ψ$")
        _shade_steady_state(ax, runs, label=False)
        _clip_transient(ax, peak, late, scale, "angle")
        _title(ax, "rotation error e$_ψ$ (reference − true)")
    else:
        unit, scale = _angle_unit(late or peak)
        for i, run in enumerate(runs):
            ax.plot(*_envelope(run.t, np.abs(run.error[:, 2]) * scale), color=_color(runs, i), ls=_linestyle(runs, i),
                    lw=1.1)
        ax.set_yscale("log")
        _shade_steady_state(ax, runs, label=False)
        _clip_transient(ax, peak, late, scale, "angle", log=True)
        _log_floor(ax, runs, lambda r: np.abs(r.error[:, 2]), scale)
        _title(ax, "rotation error |e$_ψ$| (log scale)")
    ax.set_ylabel(f"rotation error [{unit}]")


def _draw_drive_forces(axes: Sequence[Axes], runs: Sequence[RunRecord]) -> None:
    single = len(runs) == 1
    limits = {r.max_drive_force for r in runs if r.max_drive_force}
    limit = min(limits) if limits else None
    legend_done = False
    for d, ax in enumerate(axes):
        peak, late = _peaks(runs, lambda r, d=d: r.applied[:, d])
        for i, run in enumerate(runs):
            color = DRIVE_COLORS[d] if single else _color(runs, i)
            ax.plot(*_envelope(run.t, run.applied[:, d]), color=color, ls=_linestyle(runs, i),
                    lw=1.2 if single else _overlay_width(i, len(runs)),
                    label="applied" if single else None)
            sat = run.saturated[:, d]
            if single and sat.any():
                ax.plot(*_envelope(run.t, run.commanded[:, d]), color="0.35", ls="--", lw=0.8,
                        label="commanded")
                ax.fill_between(run.t, 0, 1, where=sat, step="mid", color="#d62728",
                                alpha=0.15, lw=0, transform=ax.get_xaxis_transform(),
                                label="saturated")
        bounds = [b for b in (constraint_bounds(r) for r in runs) if b is not None]
        drawn = False
        for b_lo, b_hi, _ in bounds[:1]:  # the constraint of the (first) constrained run
            for value in (b_lo[d], b_hi[d]):
                if np.isfinite(value) and (limit is None or abs(abs(value) - limit) > 1e-9):
                    ax.axhline(value, color="#9467bd", ls="--", lw=1.0,
                               label="GPC constraint" if not drawn else None)
                    drawn = True
        # A limit line only on the side a force comes near: a distant one flattens the curve.
        if limit is not None:
            hi = max(float(np.nanmax(r.applied[:, d])) for r in runs)
            lo = min(float(np.nanmin(r.applied[:, d])) for r in runs)
            sides = [s for s, near in ((1, hi > 0.5 * limit), (-1, lo < -0.5 * limit)) if near]
            for k, sign in enumerate(sides):
                constrained = any(np.isfinite(b[1][d]) and abs(b[1][d] - limit) < 1e-9 for b in bounds)
                ax.axhline(sign * limit, color="#d62728", ls=":", lw=1.1,
                           label=(f"limit ±{limit:g} N" + (" (= GPC constraint)" if constrained else ""))
                           if k == 0 else None)
        _min_span(ax, 1.0)
        _clip_transient(ax, peak, late, 1.0, "force")
        ax.set_ylabel(f"drive {d + 1} [N]")
        # One legend, where there is more than the applied force to tell apart.
        handles, _ = ax.get_legend_handles_labels()
        if len(handles) > 1 and not legend_done:
            ax.legend(loc="best", fontsize=7, ncol=2)
            legend_done = True
    _title(axes[0], f"drive forces (applied){_limit_note(runs)}")


def _limit_note(runs: Sequence[RunRecord]) -> str:
    """Title suffix on the force limit: reached (how often), near, or not reached."""
    limits = {r.max_drive_force for r in runs if r.max_drive_force}
    if not limits:
        return ""
    limit = min(limits)
    if any(bool(r.saturated.any()) for r in runs):
        steps = sum(int(r.saturated.any(axis=1).sum()) for r in runs)
        return f"; saturated at ±{limit:g} N in {steps} samples"
    if _peaks(runs, lambda r: r.applied)[0] > 0.5 * limit:
        return f"; limit ±{limit:g} N"
    return f"; limit ±{limit:g} N not reached"


#: Drive forces of several runs "coincide" when, on every drive, the largest difference from the
#: runs' median is below this fraction of the forces' range: overlaid, they would hide each other.
FORCES_COINCIDE = 0.25


def _median_forces(runs: Sequence[RunRecord]) -> np.ndarray:
    """Per sample and drive, the median of the runs' applied forces [N], (n, 4)."""
    return np.asarray(np.nanmedian(np.stack([r.applied for r in runs]), axis=0), dtype=float)


def forces_coincide(runs: Sequence[RunRecord]) -> bool:
    """Tell whether several runs' drive forces lie on top of each other (drawn then as differences).

    Only runs of the same reference on the same time base compare sample by sample.

    Parameters
    ----------
    runs : sequence of RunRecord
        Two or more runs.

    Returns
    -------
    bool
        True when on every drive max |F_i − median| < :data:`FORCES_COINCIDE` × the range of the forces.
    """
    if len(runs) < 2 or not _same_reference(runs):
        return False
    median = _median_forces(runs)
    for d in range(median.shape[1]):
        spread = max(float(np.nanmax(r.applied[:, d]) - np.nanmin(r.applied[:, d])) for r in runs)
        diff = max(float(np.nanmax(np.abs(r.applied[:, d] - median[:, d]))) for r in runs)
        if not diff < FORCES_COINCIDE * spread:
            return False
    return True


def _draw_drive_differences(ax_forces: Axes, axes: Sequence[Axes], runs: Sequence[RunRecord]) -> None:
    """Draw the runs' median drive forces, then per drive each run's force minus that median.

    The median, not one run: with three runs or more it follows the majority, so a run that
    rings or lags stands out alone instead of imprinting its ripple on every difference.
    """
    median = _median_forces(runs)
    t = runs[0].t
    for d in range(median.shape[1]):
        ax_forces.plot(*_envelope(t, median[:, d]), color=DRIVE_COLORS[d], lw=1.1, label=f"drive {d + 1}")
    ax_forces.set_ylabel("F [N]")
    ax_forces.legend(loc="best", fontsize=7, ncol=4)
    _title(ax_forces, f"drive forces (applied), median of the runs{_limit_note(runs)}")
    spread = 0.0
    for d, ax in enumerate(axes):
        ax.axhline(0.0, color="0.6", lw=0.6)
        for i, run in enumerate(runs):
            delta = run.applied[:, d] - median[:, d]
            spread = max(spread, float(np.nanmax(np.abs(delta))))
            ax.plot(*_envelope(run.t, delta), color=_color(runs, i), ls=_linestyle(runs, i),
                    lw=_overlay_width(i, len(runs)))
        _min_span(ax, 0.2)
        ax.set_ylabel(f"ΔF{d + 1} [N]")
    _title(axes[0], f"each run's drive force minus the median (the runs differ by ≤ {spread:.2g} N)")


def _draw_internal_force(ax: Axes, runs: Sequence[RunRecord]) -> None:
    peak, late = _peaks(runs, lambda r: r.internal_force)
    for i, run in enumerate(runs):
        ax.plot(*_envelope(run.t, run.internal_force), color="k" if len(runs) == 1 else _color(runs, i),
                ls=_linestyle(runs, i), lw=1.2 if len(runs) == 1 else _overlay_width(i, len(runs)))
    ax.axhline(0.0, color="0.6", lw=0.6)
    if peak < 1e-6:
        # Exactly zero up to rounding: a ±1 N scale instead of magnified round-off.
        ax.set_ylim(-1.0, 1.0)
        ax.annotate(f"zero up to round-off (max |F$_{{int}}$| = {peak:.1g} N)", xy=(0.5, 0.8),
                    xycoords="axes fraction", ha="center", va="top", fontsize=8, color="0.3")
    else:
        _min_span(ax, 2.0)
        _clip_transient(ax, peak, late, 1.0, "force")
    ax.set_ylabel("F$_{int}$ [N]")
    preloads = [b[2] for b in (constraint_bounds(r) for r in runs) if b is not None and b[2]]
    if preloads:
        _title(ax, f"internal force (null space of J$^T$); {preloads[0]}")
    else:
        _title(ax, "internal force (null space of J$^T$: preload, moves nothing)")


# --- controller: step time against the deadline, stage times, GPC cost -------------------------
