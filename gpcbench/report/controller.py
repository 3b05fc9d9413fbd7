"""Controller figure of one or several runs: step time against the deadline, time per stage, criterion value."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from gpcbench.report.data import STAGES, RunRecord
from gpcbench.report.style import (
    _color,
    _envelope,
    _figure_legend,
    _linestyle,
    _run_title,
    _suptitle,
    _time_axes,
    _title,
)


def controller_figure(runs: Sequence[RunRecord]) -> Figure:
    """Draw the controller step time against the sample-time deadline, time per stage, and GPC cost.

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
        _draw_cost(ax_cost, runs, gpc)
        time_axes.append(ax_cost)
    _time_axes(time_axes, runs)
    if not gpc:
        ax_step.set_title("PSD: no criterion, so no cost panel", loc="right", fontsize=8,
                          color="0.35")
    _suptitle(fig, _run_title(runs).replace("\n", " — ") if len(runs) == 1 else _run_title(runs))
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
        color = _color(runs, i)  # the family colour, alone or in an overlay
        ax.plot(*_envelope(run.t[ok], step[ok]), color=color, ls=_linestyle(runs, i), lw=0.7,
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


def _stage_medians(run: RunRecord, stages: Sequence[str]) -> np.ndarray:
    """Median time per stage [µs], and last the median of the rest of the step (bookkeeping, logging).

    Medians, not means: a few scheduler hiccups of milliseconds pull a mean far above the typical
    sample. The rest is the median of the step minus the stages of that same sample.
    """
    present = [s for s in stages if s in run.stages and np.isfinite(run.stages[s]).any()]
    medians = np.array([float(np.nanmedian(run.stages[s])) if s in present else 0.0 for s in stages])
    step = run.step_time_us
    if not np.isfinite(step).any():
        return np.append(medians, 0.0)
    parts = np.sum([np.nan_to_num(run.stages[s]) for s in present], axis=0) if present else 0.0
    rest = float(np.nanmedian(step - parts))
    return np.append(medians, max(rest, 0.0))


def _draw_stages(ax: Axes, runs: Sequence[RunRecord]) -> None:
    stages = [s for s in STAGES
              if any(s in r.stages and np.isfinite(r.stages[s]).any() for r in runs)]
    names = [*stages, "rest of step"]
    n = len(runs)
    height = 0.8 / n
    y = np.arange(len(names), dtype=float)
    for i, run in enumerate(runs):
        median = _stage_medians(run, stages)
        ax.barh(y - 0.4 + height * (i + 0.5), median, height=height * 0.9,
                color=_color(runs, i))
        if n == 1:
            for yy, m in zip(y, median, strict=True):
                ax.text(m, yy, f" {m:.0f}", va="center", ha="left", fontsize=7)
    ax.set_yticks(y, names, fontsize=8)
    ax.set_ylim(len(names) - 0.5, -0.5)
    ax.set_xlabel("median time per step [µs]")
    _title(ax, "time per stage")
    ax.grid(True, axis="x", lw=0.4, alpha=0.5)
    if n == 1:
        ax.set_xlim(right=ax.get_xlim()[1] * 1.2)


def _draw_cost(ax: Axes, runs: Sequence[RunRecord], gpc: Sequence[tuple[int, RunRecord]]) -> None:
    single = len(runs) == 1
    for i, run in gpc:
        cost = np.where(run.cost > 0, run.cost, np.nan)
        ax.plot(*_envelope(run.t, cost), color="k" if single else _color(runs, i), ls=_linestyle(runs, i), lw=1.1)
    ax.set_yscale("log")
    ax.set_ylabel("criterion J [-]")
    title = "GPC criterion at the optimum, J = ‖Q$_y$(ŷ − w)‖² + ‖Q$_u$u‖²"
    _title(ax, title + ("" if single else " (GPC runs only)"))
