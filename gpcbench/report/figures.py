"""Figures of logged runs: the paper's Fig. 5/6 layout, and controller timing and cost.

Everything here takes :class:`~gpcbench.report.data.RunRecord` objects and returns
:class:`matplotlib.figure.Figure` objects built without pyplot (no global figure manager and
no backend switch, so a notebook's own backend is left alone; ``savefig`` renders with Agg).
One run is drawn in detail (signed errors, each drive in its own colour); several runs are
overlaid on shared axes, one colour per run, errors as magnitudes on log scales so that a
steady-state offset and an error converging to zero are told apart at a glance.

Axes carry a label (``Axes.get_label()``) naming their content (``path``, ``position_error``,
``rotation``, ``rotation_error``, ``drive1`` .. ``drive4``, ``internal_force``, ``step_time``,
``stages``, ``cost``) so tests and users can find them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from gpcbench.report.data import STAGES, RunRecord

__all__ = ["RUN_COLORS", "DRIVE_COLORS", "TRANSIENT_S", "overview_figure", "controller_figure",
           "build_figures"]

#: One colour per run in overlays (tab10, blue and red first for the common two-run case).
RUN_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
              "#17becf", "#bcbd22", "#7f7f7f")
#: One colour per drive in a single-run figure.
DRIVE_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd")
#: Start-up window [s]: a peak inside it that dwarfs the rest is left off the y-axis scale.
TRANSIENT_S = 0.5
#: A start-up peak this many times the later peak counts as a transient to clip.
TRANSIENT_RATIO = 3.0
_REF_STYLE: dict[str, Any] = {"color": "0.55", "lw": 4.0, "alpha": 0.45, "solid_capstyle": "round"}
_SS_STYLE: dict[str, Any] = {"color": "0.5", "alpha": 0.12, "lw": 0}


#: Lines longer than this many points are drawn as their min/max envelope per bucket of samples:
#: a 10-minute run has 30 000 samples per line for ~1500 pixels, and every peak stays visible.
MAX_LINE_POINTS = 6000


def _envelope(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) thinned to at most ~MAX_LINE_POINTS points keeping each bucket's min and max."""
    y = np.asarray(y, dtype=float)
    n = len(y)
    if n <= MAX_LINE_POINTS:
        return t, y
    size = -(-n // (MAX_LINE_POINTS // 2))
    m = n // size * size
    buckets = y[:m].reshape(-1, size)
    low = np.argmin(np.where(np.isnan(buckets), np.inf, buckets), axis=1)
    high = np.argmax(np.where(np.isnan(buckets), -np.inf, buckets), axis=1)
    base = np.arange(0, m, size)
    idx = np.unique(np.concatenate([base + low, base + high, np.arange(m, n)]))
    return np.asarray(t)[idx], y[idx]


def _color(i: int) -> str:
    return RUN_COLORS[i % len(RUN_COLORS)]


def _overlay_width(i: int, n: int) -> float:
    """Line width of run i of n where curves coincide: earlier runs wider, so each stays visible."""
    return 1.0 + 0.55 * (n - 1 - i) if n <= 4 else 1.0


def _linestyle(i: int) -> str:
    # Past ten runs the colours repeat; the line style tells them apart.
    return ("-", "--", ":", "-.")[(i // len(RUN_COLORS)) % 4]


# --- scaling ---------------------------------------------------------------------------------

def _peaks(runs: Sequence[RunRecord], values) -> tuple[float, float]:
    """Peak of |values(run)| over all runs, and the peak after the start-up window."""
    peak, late = 0.0, 0.0
    for run in runs:
        v = np.abs(np.asarray(values(run), dtype=float))
        v = v.reshape(len(run.t), -1)
        finite = np.isfinite(v)
        if not finite.any():
            continue
        peak = max(peak, float(np.max(v, where=finite, initial=0.0)))
        cut = (run.t >= run.t[0] + min(TRANSIENT_S, 0.1 * (run.t[-1] - run.t[0])))[:, None]
        late = max(late, float(np.max(v, where=finite & cut, initial=0.0)))
    return peak, late


def _clip_transient(ax: Axes, peak: float, late: float, scale: float, kind: str,
                    symmetric: bool = True, log: bool = False) -> bool:
    """Keep a start-up peak from swamping the axis; say so above the axis when clipped.

    ``peak`` and ``late`` are in SI units, ``scale`` converts them to the axis unit and
    ``kind`` (``length``, ``angle``, ``force``) picks the unit of the note.
    """
    if not (late > 0 and peak > TRANSIENT_RATIO * late):
        return False
    top = 1.15 * late * scale
    if log:
        ax.set_ylim(top=top)
    else:
        ax.set_ylim(-top if symmetric else 0.0, top)
    ax.set_title(f"start-up peak {_quantity(peak, kind)} off scale", loc="right", fontsize=8,
                 color="0.35")
    return True


def _quantity(value: float, kind: str) -> str:
    """A value in SI units as text in a readable unit (``2.1 mm``, ``40 µm``, ``26 N``)."""
    if kind == "length":
        unit, scale = ("m", 1.0) if value >= 1.0 else _length_unit(value)
    elif kind == "angle":
        unit, scale = ("rad", 1.0) if value >= 1.0 else _angle_unit(value)
    else:
        unit, scale = "N", 1.0
    return f"{value * scale:.2g} {unit}"


def _title(ax: Axes, text: str) -> None:
    ax.set_title(text, loc="left", fontsize=10)


def _min_span(ax: Axes, span: float) -> None:
    """Widen the y-axis to at least ``span``: millinewton wiggles are not worth a full panel."""
    lo, hi = ax.get_ylim()
    if hi - lo < span:
        mid = 0.5 * (hi + lo)
        ax.set_ylim(mid - 0.5 * span, mid + 0.5 * span)


def _length_unit(peak_m: float) -> tuple[str, float]:
    """mm, or µm when the errors stay below 0.1 mm."""
    return ("mm", 1e3) if peak_m >= 1e-4 else ("µm", 1e6)


def _angle_unit(peak_rad: float) -> tuple[str, float]:
    """mrad, or µrad when the errors stay below 0.1 mrad."""
    return ("mrad", 1e3) if peak_rad >= 1e-4 else ("µrad", 1e6)


def _log_floor(ax: Axes, runs: Sequence[RunRecord], values, scale: float, decades=4.0) -> None:
    """Lower limit of a log axis: the smallest late value, at most ``decades`` below the top."""
    lows = []
    for run in runs:
        v = np.asarray(values(run), dtype=float) * scale
        cut = run.t >= run.t[0] + min(TRANSIENT_S, 0.1 * (run.t[-1] - run.t[0]))
        v = v[cut & np.isfinite(v) & (v > 0)]
        if v.size:
            lows.append(float(np.percentile(v, 1)))
    top = ax.get_ylim()[1]
    if lows and top > 0:
        ax.set_ylim(bottom=max(min(lows) / 1.5, top * 10 ** -decades))


def _shade_steady_state(ax: Axes, runs: Sequence[RunRecord], label: bool) -> None:
    """Shade the steady-state window the metrics average over (the last seconds of a run)."""
    # Only a run that reached its end has a steady state (an early stop ends mid-motion).
    spans = {(round(r.t[-1] - r.steady_state_window + r.sample_time, 9), round(r.t[-1], 9))
             for r in runs if r.steady_state_window and r.status == "completed"
             and r.t[-1] - r.t[0] > r.steady_state_window}
    for i, (a, b) in enumerate(sorted(spans)):
        ax.axvspan(a, b, **_SS_STYLE, label="steady-state window" if label and i == 0 else None)


def _same_reference(runs: Sequence[RunRecord]) -> bool:
    first = runs[0].ref
    return all(r.ref.shape == first.shape and np.allclose(r.ref, first, atol=1e-9, rtol=0)
               for r in runs[1:])


def _time_axes(axes: Sequence[Axes], runs: Sequence[RunRecord]) -> None:
    t0 = min(float(r.t[0]) for r in runs)
    t1 = max(float(r.t[-1]) for r in runs)
    for ax in axes:
        ax.set_xlim(t0, t1 if t1 > t0 else t0 + 1.0)
        ax.grid(True, lw=0.4, alpha=0.5)
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel("time [s]")


def _run_title(runs: Sequence[RunRecord]) -> str:
    if len(runs) == 1:
        run = runs[0]
        reason = run.metrics.get("stop_reason")
        status = "" if run.status == "completed" else (
            f" — {run.status.upper()}" + (f" ({reason})" if reason else ""))
        return (f"{run.label}, t$_s$ = {run.sample_time * 1e3:.3g} ms{status}\n"
                f"run {run.run_id}")
    ts = sorted({round(r.sample_time * 1e3, 6) for r in runs})
    return (f"{len(runs)} runs compared, t$_s$ = {', '.join(f'{v:g}' for v in ts)} ms")


def _figure_legend(fig: Figure, runs: Sequence[RunRecord]) -> None:
    handles = [fig.axes[0].plot([], [], color=_color(i), ls=_linestyle(i), lw=2)[0]
               for i in range(len(runs))]
    labels = [r.label + ("" if r.status == "completed" else f" ({r.status})") for r in runs]
    # Below the axes: above them it would collide with the suptitle.
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(runs), 2),
               fontsize=9, frameon=False)


# --- the overview: the paper's Fig. 5/6 --------------------------------------------------------

def overview_figure(runs: Sequence[RunRecord]) -> Figure:
    """The paper's Fig. 5/6 layout for one run, or an overlay of several.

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
    fig = Figure(figsize=(12.5, 10.5) if single else (12.5, 11.0), layout="constrained")
    outer = fig.add_gridspec(1, 2, wspace=0.06)
    left = outer[0].subgridspec(4, 1, height_ratios=[2.2, 1, 1, 1])
    right = outer[1].subgridspec(5, 1)
    ax_path = fig.add_subplot(left[0], label="path")
    ax_pos = fig.add_subplot(left[1], label="position_error")
    ax_rot = fig.add_subplot(left[2], sharex=ax_pos, label="rotation")
    ax_erot = fig.add_subplot(left[3], sharex=ax_pos, label="rotation_error")
    drives = [fig.add_subplot(right[i], sharex=ax_pos, label=f"drive{i + 1}") for i in range(4)]
    ax_int = fig.add_subplot(right[4], sharex=ax_pos, label="internal_force")

    _draw_path(ax_path, runs)
    _draw_position_error(ax_pos, runs)
    _draw_rotation(ax_rot, runs)
    _draw_rotation_error(ax_erot, runs)
    _draw_drive_forces(drives, runs)
    _draw_internal_force(ax_int, runs)
    _time_axes([ax_pos, ax_rot, ax_erot], runs)
    _time_axes([*drives, ax_int], runs)
    fig.suptitle(_run_title(runs), fontsize=12)
    if not single:
        _figure_legend(fig, runs)
    return fig


def _draw_path(ax: Axes, runs: Sequence[RunRecord]) -> None:
    single = len(runs) == 1
    shared = _same_reference(runs)
    for i, run in enumerate(runs):
        if i == 0 or not shared:
            ax.plot(run.ref[:, 0] * 1e3, run.ref[:, 1] * 1e3, **_REF_STYLE,
                    label="reference" if i == 0 else None)
    for i, run in enumerate(runs):
        ax.plot(run.pose[:, 0] * 1e3, run.pose[:, 1] * 1e3, color=_color(i), ls=_linestyle(i),
                lw=1.3 if single else _overlay_width(i, len(runs)),
                label="true pose" if single else None)
    ref = runs[0].ref * 1e3
    ax.plot(ref[0, 0], ref[0, 1], "o", color="k", ms=5, label="start")
    completed = all(r.status == "completed" for r in runs)
    ax.plot(ref[-1, 0], ref[-1, 1], "s", color="k", ms=5, mfc="none",
            label="end" if completed else "end of the log")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("z [mm]")
    _title(ax, "platform path in the x–z plane")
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
        unit, scale = "mm", 1e3
        for i, run in enumerate(runs):
            ax.plot(*_envelope(run.t, run.position_error * scale), color=_color(i), ls=_linestyle(i), lw=1.1)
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
            color = "k" if shared else _color(i)
            ax.plot(*_envelope(run.t, run.ref[:, 2] * 1e3), color=color, ls=_linestyle(i), lw=1.3)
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
        unit, scale = "mrad", 1e3
        for i, run in enumerate(runs):
            ax.plot(*_envelope(run.t, np.abs(run.error[:, 2]) * scale), color=_color(i), ls=_linestyle(i),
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
    any_saturated = any(bool(r.saturated.any()) for r in runs)
    legend_done = False
    for d, ax in enumerate(axes):
        peak, late = _peaks(runs, lambda r, d=d: r.applied[:, d])
        for i, run in enumerate(runs):
            color = DRIVE_COLORS[d] if single else _color(i)
            ax.plot(*_envelope(run.t, run.applied[:, d]), color=color, ls=_linestyle(i),
                    lw=1.2 if single else _overlay_width(i, len(runs)),
                    label="applied" if single else None)
            sat = run.saturated[:, d]
            if single and sat.any():
                ax.plot(*_envelope(run.t, run.commanded[:, d]), color="0.35", ls="--", lw=0.8,
                        label="commanded")
                ax.fill_between(run.t, 0, 1, where=sat, step="mid", color="#d62728",
                                alpha=0.15, lw=0, transform=ax.get_xaxis_transform(),
                                label="saturated")
        # A limit line only on the side a force comes near: a distant one flattens the curve.
        if limit is not None:
            hi = max(float(np.nanmax(r.applied[:, d])) for r in runs)
            lo = min(float(np.nanmin(r.applied[:, d])) for r in runs)
            sides = [s for s, near in ((1, hi > 0.5 * limit), (-1, lo < -0.5 * limit)) if near]
            for k, sign in enumerate(sides):
                ax.axhline(sign * limit, color="#d62728", ls=":", lw=1.1,
                           label=f"limit ±{limit:g} N" if k == 0 else None)
        _min_span(ax, 1.0)
        _clip_transient(ax, peak, late, 1.0, "force")
        ax.set_ylabel(f"drive {d + 1} [N]")
        # One legend, where there is more than the applied force to tell apart.
        handles, _ = ax.get_legend_handles_labels()
        if len(handles) > 1 and not legend_done:
            ax.legend(loc="best", fontsize=7, ncol=2)
            legend_done = True
    if limit is None:
        note = ""
    elif any_saturated:
        steps = sum(int(r.saturated.any(axis=1).sum()) for r in runs)
        note = f"; saturated at ±{limit:g} N in {steps} samples"
    elif _peaks(runs, lambda r: r.applied)[0] > 0.5 * limit:
        note = f"; limit ±{limit:g} N"
    else:
        note = f"; limit ±{limit:g} N not reached"
    _title(axes[0], f"drive forces (applied){note}")


def _draw_internal_force(ax: Axes, runs: Sequence[RunRecord]) -> None:
    peak, late = _peaks(runs, lambda r: r.internal_force)
    for i, run in enumerate(runs):
        ax.plot(*_envelope(run.t, run.internal_force), color="k" if len(runs) == 1 else _color(i),
                ls=_linestyle(i), lw=1.2 if len(runs) == 1 else _overlay_width(i, len(runs)))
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
    _title(ax, "internal force (null space of J$^T$: preload, moves nothing)")


# --- controller: step time against the deadline, stage times, GPC cost -------------------------

def controller_figure(runs: Sequence[RunRecord]) -> Figure:
    """Controller step time against the sample-time deadline, time per stage, and GPC cost.

    Parameters
    ----------
    runs : sequence of RunRecord
        One run or several (one colour per run). The cost panel is drawn when at least one
        run is GPC (PSD has no criterion).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not runs:
        raise ValueError("controller_figure needs at least one run")
    gpc = [(i, r) for i, r in enumerate(runs) if r.is_gpc and np.isfinite(r.cost).any()]
    rows = 2 if gpc else 1
    fig = Figure(figsize=(12.5, 7.5 if gpc else 4.2), layout="constrained")
    gs = fig.add_gridspec(rows, 2, width_ratios=[3, 1.15])
    ax_step = fig.add_subplot(gs[0, 0], label="step_time")
    ax_stage = fig.add_subplot(gs[:, 1], label="stages")
    _draw_step_time(ax_step, runs)
    _draw_stages(ax_stage, runs)
    time_axes = [ax_step]
    if gpc:
        ax_cost = fig.add_subplot(gs[1, 0], sharex=ax_step, label="cost")
        _draw_cost(ax_cost, gpc, single=len(runs) == 1)
        time_axes.append(ax_cost)
    _time_axes(time_axes, runs)
    if not gpc:
        ax_step.set_title("PSD: no criterion, so no cost panel", loc="right", fontsize=8,
                          color="0.35")
    fig.suptitle(_run_title(runs).replace("\n", " — ") if len(runs) == 1 else _run_title(runs),
                 fontsize=12)
    if len(runs) > 1:
        _figure_legend(fig, runs)
    return fig


def _draw_step_time(ax: Axes, runs: Sequence[RunRecord]) -> None:
    single = len(runs) == 1
    lo, hi = np.inf, 0.0
    for i, run in enumerate(runs):
        step = run.step_time_us
        ok = np.isfinite(step) & (step > 0)
        if not ok.any():
            continue
        color = "#1f77b4" if single else _color(i)
        ax.plot(*_envelope(run.t[ok], step[ok]), color=color, ls=_linestyle(i), lw=0.7,
                alpha=0.9 if single else 0.75, label="step time" if single else None)
        median = float(np.median(step[ok]))
        if single:
            ax.axhline(median, color="k", ls="-.", lw=0.9, label=f"median {median:.0f} µs")
        miss = ok & (step > run.sample_time * 1e6)
        if miss.any():
            ax.plot(run.t[miss], step[miss], "x", color="#d62728", ms=5,
                    label=f"deadline misses ({int(miss.sum())})" if single or i == 0 else None)
        lo, hi = min(lo, float(step[ok].min())), max(hi, float(step[ok].max()))
    deadlines = sorted({r.sample_time for r in runs if np.isfinite(r.sample_time)})
    for j, ts in enumerate(deadlines):
        ax.axhline(ts * 1e6, color="#d62728", ls="--", lw=1.3,
                   label=f"deadline = t$_s$ = {ts * 1e3:g} ms" if j == 0 else None)
    ax.set_yscale("log")
    if np.isfinite(lo):
        top = max(hi, max(deadlines, default=0.0) * 1e6) * 2.0
        ax.set_ylim(lo / 2.0, top)
    ax.set_ylabel("controller step [µs]")
    _title(ax, "controller step time (whole step) against the deadline")
    ax.legend(loc="upper right", fontsize=8, ncol=4)


def _stage_means(run: RunRecord, stages: Sequence[str]) -> np.ndarray:
    """Mean time per stage [µs], and last the rest of the step (bookkeeping, logging)."""
    means = np.array([float(np.nanmean(run.stages[s])) if s in run.stages
                      and np.isfinite(run.stages[s]).any() else 0.0 for s in stages])
    step = run.step_time_us[np.isfinite(run.step_time_us)]
    rest = float(step.mean()) - float(means.sum()) if step.size else 0.0
    return np.append(means, max(rest, 0.0))


def _draw_stages(ax: Axes, runs: Sequence[RunRecord]) -> None:
    # Means, not medians: the means of the stages add up to the mean step.
    stages = [s for s in STAGES
              if any(s in r.stages and np.isfinite(r.stages[s]).any() for r in runs)]
    names = [*stages, "rest of step"]
    n = len(runs)
    height = 0.8 / n
    y = np.arange(len(names), dtype=float)
    for i, run in enumerate(runs):
        mean = _stage_means(run, stages)
        ax.barh(y - 0.4 + height * (i + 0.5), mean, height=height * 0.9,
                color="#1f77b4" if n == 1 else _color(i))
        if n == 1:
            for yy, m in zip(y, mean, strict=True):
                ax.text(m, yy, f" {m:.0f}", va="center", ha="left", fontsize=7)
    ax.set_yticks(y, names, fontsize=8)
    ax.set_ylim(len(names) - 0.5, -0.5)
    ax.set_xlabel("mean time per step [µs]")
    _title(ax, "time per stage")
    ax.grid(True, axis="x", lw=0.4, alpha=0.5)
    if n == 1:
        ax.set_xlim(right=ax.get_xlim()[1] * 1.2)


def _draw_cost(ax: Axes, gpc: Sequence[tuple[int, RunRecord]], single: bool) -> None:
    for i, run in gpc:
        cost = np.where(run.cost > 0, run.cost, np.nan)
        ax.plot(*_envelope(run.t, cost), color="k" if single else _color(i), ls=_linestyle(i), lw=1.1)
    ax.set_yscale("log")
    ax.set_ylabel("criterion J [-]")
    title = "GPC criterion at the optimum, J = ‖Q$_y$(ŷ − w)‖² + ‖Q$_u$u‖²"
    _title(ax, title + ("" if single else " (GPC runs only)"))


def build_figures(runs: Sequence[RunRecord]) -> dict[str, Figure]:
    """Every report figure, by file stem, without saving anything.

    Parameters
    ----------
    runs : sequence of RunRecord
        One run or several.

    Returns
    -------
    dict of str to Figure
        ``overview`` (paper Fig. 5/6 layout) and ``controller`` (timing and cost).
    """
    return {"overview": overview_figure(runs), "controller": controller_figure(runs)}
