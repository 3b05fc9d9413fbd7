"""Shared look of the run figures: colours, line styles, units, envelopes, titles and legends.

Helpers for :mod:`~gpcbench.report.overview` and :mod:`~gpcbench.report.controller`; they take
:class:`~gpcbench.report.data.RunRecord` objects and matplotlib axes, and draw nothing themselves.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from gpcbench.report.data import RunRecord

__all__ = ["DRIVE_COLORS", "FAMILY_COLORS", "MAX_LINE_POINTS", "OTHER_COLORS", "RUN_COLORS", "TRANSIENT_S", "fit_text"]

#: One palette per controller family (``RunRecord.controller``), so that a family has its colour
#: in every figure of every report: the k-th run of a family in a report takes the k-th shade
#: and the k-th line style. Runs of any other controller take :data:`OTHER_COLORS`.
FAMILY_COLORS = {
    "gpc-absolute": ("#1f77b4", "#6baed6", "#08306b", "#4292c6"),
    "gpc-incremental": ("#d62728", "#fb6a4a", "#67000d", "#ef3b2c"),
    "psd": ("#2ca02c", "#74c476", "#00441b", "#41ab5d"),
}
OTHER_COLORS = ("#9467bd", "#8c564b", "#e377c2", "#7f7f7f")
#: Every run colour, families first (kept for callers of earlier versions).
RUN_COLORS = (*(c for palette in FAMILY_COLORS.values() for c in palette), *OTHER_COLORS)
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


def _family_rank(runs: Sequence[RunRecord], i: int) -> tuple[tuple[str, ...], int]:
    """Return the palette of run i's controller family, and how many runs of that family come before it."""
    family = runs[i].controller
    rank = sum(1 for r in runs[:i] if r.controller == family)
    return FAMILY_COLORS.get(family, OTHER_COLORS), rank


def _color(runs: Sequence[RunRecord], i: int) -> str:
    """Colour of run i in an overlay: its controller family's, a shade per run of the family."""
    palette, rank = _family_rank(runs, i)
    return palette[rank % len(palette)]


def _overlay_width(i: int, n: int) -> float:
    """Line width of run i of n where curves coincide: earlier runs wider, so each stays visible."""
    return 1.0 + 0.55 * (n - 1 - i) if n <= 4 else 1.0


def _linestyle(runs: Sequence[RunRecord], i: int) -> str:
    """Line style of run i: solid for a family's first run, then dashed, dotted, dash-dotted."""
    _, rank = _family_rank(runs, i)
    return ("-", "--", ":", "-.")[rank % 4]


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
    """Write a value in SI units as text in a readable unit (``2.1 mm``, ``40 µm``, ``26 N``)."""
    if kind == "length":
        unit, scale = ("m", 1.0) if value >= 1.0 else ("mm", 1e3) if value >= 1e-4 else ("µm", 1e6)
    elif kind == "angle":
        unit, scale = ("rad", 1.0) if value >= 1.0 else ("mrad", 1e3) if value >= 1e-4 else ("µrad", 1e6)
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


#: Tracking errors are drawn in µm and µrad in every figure, single runs and overlays alike, so
#: that figures of different reports read against each other; mm and mrad only from this peak on
#: (a diverging run), where µm tick labels would run to five digits.
ERROR_UNIT_SWITCH = 1e-2


def _length_unit(peak_m: float) -> tuple[str, float]:
    """Return the unit of a position error axis: µm, or mm for errors of :data:`ERROR_UNIT_SWITCH` m and more."""
    return ("mm", 1e3) if peak_m >= ERROR_UNIT_SWITCH else ("µm", 1e6)


def _angle_unit(peak_rad: float) -> tuple[str, float]:
    """Return the unit of a rotation error axis: µrad, or mrad for errors of :data:`ERROR_UNIT_SWITCH` rad and more."""
    return ("mrad", 1e3) if peak_rad >= ERROR_UNIT_SWITCH else ("µrad", 1e6)


def _plain_number(value: float, _pos: object = None) -> str:
    """Tick label of a log axis as a plain number: ``0.1``, ``1``, ``10``, ``100`` (no 10^k, no 2×10^k)."""
    return f"{value:.10g}" if value >= 1e-3 else f"{value:.0e}"


def _log_floor(ax: Axes, runs: Sequence[RunRecord], values, scale: float, decades=4.0) -> None:
    """Limits and ticks of a log error axis.

    The lower limit is the smallest late value, at most ``decades`` below the top and at least two
    decades below it, so that at least two labelled decades show (a span of less than a decade
    shows only minor ticks such as 2×10⁻¹, 3×10⁻¹); the labels are plain numbers in the axis unit.
    """
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    lows = []
    for run in runs:
        v = np.asarray(values(run), dtype=float) * scale
        cut = run.t >= run.t[0] + min(TRANSIENT_S, 0.1 * (run.t[-1] - run.t[0]))
        v = v[cut & np.isfinite(v) & (v > 0)]
        if v.size:
            lows.append(float(np.percentile(v, 1)))
    top = ax.get_ylim()[1]
    if lows and top > 0:
        ax.set_ylim(bottom=min(max(min(lows) / 1.5, top * 10 ** -decades), top * 1e-2))
    ax.yaxis.set_major_locator(LogLocator(base=10.0, numticks=12))
    ax.yaxis.set_major_formatter(FuncFormatter(_plain_number))
    ax.yaxis.set_minor_formatter(NullFormatter())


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
    """Name the runs below the axes, in as many columns as fit; labels too long for one are wrapped."""
    handles = [Line2D([], [], color=_color(runs, i), ls=_linestyle(runs, i), lw=2) for i in range(len(runs))]
    labels = [r.label + ("" if r.status == "completed" else f" ({r.status})") for r in runs]
    renderer = _renderer(fig)
    room = 0.96 * fig.bbox.width
    for ncol in range(min(len(runs), 3), 0, -1):
        # Below the axes: above them it would collide with the suptitle.
        legend = fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=9, frameon=False)
        width = legend.get_window_extent(renderer).width
        if width <= room:
            return
        legend.remove()
    longest = max(len(label) for label in labels)
    chars = max(20, int(longest * room / width) - 2)
    wrapped = [textwrap.fill(label, chars, break_long_words=True) for label in labels]
    fig.legend(handles, wrapped, loc="outside lower center", ncol=1, fontsize=9, frameon=False)


def _suptitle(fig: Figure, text: str, fontsize: float = 12) -> None:
    """Set the figure title, its lines wrapped where one would be wider than the figure."""
    fit_text(fig, fig.suptitle(text, fontsize=fontsize))


def fit_text(fig: Figure, artist: Any, fraction: float = 0.96) -> None:
    """Wrap a text artist's lines where one would be wider than `fraction` of the figure.

    The one wrapping of figure text (report, plan and sweep figures): measured with the figure's
    renderer, so it holds for any font size.

    Parameters
    ----------
    fig : Figure
    artist : matplotlib.text.Text
        A title, suptitle or label already on `fig`.
    fraction : float
        Share of the figure width the text may take.
    """
    text = artist.get_text()
    width = artist.get_window_extent(_renderer(fig)).width
    room = fraction * fig.bbox.width
    if width > room and text:
        longest = max(len(line) for line in text.splitlines())
        chars = max(20, int(longest * room / width) - 2)
        artist.set_text("\n".join(textwrap.fill(line, chars, break_long_words=True) for line in text.splitlines()))


def _renderer(fig: Figure) -> Any:
    """Return a renderer to measure text with (an Agg canvas when the figure has none that can draw)."""
    canvas: Any = fig.canvas
    if not hasattr(canvas, "get_renderer"):
        canvas = FigureCanvasAgg(fig)
    return canvas.get_renderer()


# --- the overview: the paper's Fig. 5/6 --------------------------------------------------------

