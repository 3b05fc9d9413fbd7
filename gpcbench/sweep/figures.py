"""Sweep figures: each gated metric against each swept field (PNG, Agg, no display).

One figure per (metric, field). The x axis is the field (numeric, log-scaled
when its values span a factor of 50 or more, or categorical); each series is
one combination of the other swept fields (seeds excepted: several seeds show
as faint markers with a line through their mean). Gate thresholds on the
metric are dashed lines. Units come from the metric key suffix
(``_mm``, ``_mrad``, ``_N``, ``_us``, ``_s``).
"""

from __future__ import annotations

import json
import math
import re
import textwrap
from pathlib import Path
from typing import Any

from gpcbench._files import replacing
from gpcbench.sweep.gates import parse_condition
from gpcbench.sweep.names import SEED_FIELD

_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*")
_GATE_STYLES = ("--", "-.", ":", (0, (5, 2, 1, 2, 1, 2)))
_UNITS = (("_mrad", "mrad"), ("_mm", "mm"), ("_us", "µs"), ("_N", "N"), ("_s", "s"))
_COUNTS = {"steps", "saturated_steps", "deadline_misses"}
_SAFE = re.compile(r"[^A-Za-z0-9._=+-]+")
DEFAULT_METRIC = "tracking.position_rms_mm"
#: Legend labels (series, gates) are wrapped to this many characters per line.
LEGEND_CHARS = 34


def metric_unit(key: str) -> str:
    """Return the unit of a metric from its key suffix (``samples`` for counts, ``-`` when dimensionless)."""
    for suffix, unit in _UNITS:
        if key.endswith(suffix):
            return unit
    return "samples" if key.split(".")[-1] in _COUNTS else "-"


def metric_label(key: str) -> str:
    """Axis label: ``steady state position [mm]``."""
    name = key.split(".")[-1]
    for suffix, _ in _UNITS:
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    text = name.replace("_", " ") + (" error" if key.startswith("tracking.") else "")
    return f"{text} [{metric_unit(key)}]"


def _short(field: str) -> str:
    return "seed" if field == SEED_FIELD else field.split(".")[-1]


#: Units of swept fields whose unit depends on the run (λu: 1/N absolute, s/N incremental).
_WEIGHT_UNITS = {"gpc-absolute": "1/N", "gpc-incremental": "s/N"}


def _field_text(field: str, row: dict[str, Any]) -> str:
    """Return the value of `field` in `row` for a legend, with its unit where it has one (λu)."""
    text = _text(row.get(field))
    if field == "controller.input_weight" and row.get("controller") in _WEIGHT_UNITS:
        text += f" {_WEIGHT_UNITS[row['controller']]}"
    return text


def _text(value: Any) -> str:
    if isinstance(value, float):
        return _tick_labels([value])[0]
    if isinstance(value, str):
        return value
    return json.dumps(value)


def _tick_labels(values: list[float]) -> list[str]:
    """Tick texts in one style: plain (10, 0.5) or all scientific (3e-5, 1e-4)."""
    if all(v == 0 or 1e-3 <= abs(v) < 1e5 for v in values):
        return [f"{v:g}" for v in values]
    out = []
    for v in values:
        mantissa, exponent = f"{v:.3e}".split("e")
        out.append(f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}")
    return out


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def sweep_figure(
    rows: list[dict[str, Any]],
    metric: str,
    field: str,
    varied: list[str],
    gates: list[dict[str, Any]] | None = None,
    title: str = "",
):
    """Draw ``metric`` against ``field`` for the summary rows.

    Parameters
    ----------
    rows : list of dict
        Summary rows (field columns and flattened metric keys).
    metric : str
        Dotted metric key.
    field : str
        Swept field on the x axis.
    varied : list of str
        Every swept field taking more than one value (the others group the series).
    gates : list of dict, optional
        Gates (``check``, ``when``, ``label``); those on ``metric`` are drawn as thresholds.
    title : str
        Title prefix (the sweep name).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    from gpcbench.report.style import fit_text  # the one text wrapping of every figure

    rows = sorted(rows, key=lambda r: r["index"])
    others = [f for f in varied if f not in (field, SEED_FIELD)]
    seeds_varied = SEED_FIELD in varied and field != SEED_FIELD
    xs = [r.get(field) for r in rows]
    categorical = not all(_is_number(x) for x in xs)
    categories: list[str] = []
    for x in xs:
        if _text(x) not in categories:
            categories.append(_text(x))

    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        # One other field: the legend title names it and the labels are its values.
        key = ", ".join(_field_text(o, r) if len(others) == 1 else f"{_short(o)}={_field_text(o, r)}"
                        for o in others)
        groups.setdefault(key, []).append(r)

    fig = Figure(figsize=(7.5, 4.6), dpi=110, layout="constrained")
    ax = fig.add_subplot()
    n_groups = len(groups)
    width = 0.6 / max(n_groups, 1) if categorical else 0.0
    missing = 0
    drawn_at: dict[Any, float] = {}  # x of each row's marker (categorical: with its series' offset)
    for g, (label, members) in enumerate(groups.items()):
        offset = (g - (n_groups - 1) / 2) * width
        pts: list[tuple[float, float]] = []
        for r in members:
            y = r.get(metric)
            if y is None:
                missing += 1
                continue
            x = categories.index(_text(r.get(field))) + offset if categorical else float(r[field])
            drawn_at[r["index"]] = x
            pts.append((x, float(y)))
        if not pts:
            continue
        pts.sort()
        # Hollow markers of different shapes keep coinciding series visible.
        marker = _MARKERS[g % len(_MARKERS)]
        size = max(4.0, 9.0 - 0.8 * g)
        if seeds_varied:
            line = ax.plot(
                [p[0] for p in pts],
                [p[1] for p in pts],
                linestyle="none",
                marker=marker,
                alpha=0.35,
                markersize=4,
                fillstyle="none",
            )[0]
            xs_u = sorted({p[0] for p in pts})
            means = [sum(p[1] for p in pts if p[0] == x) / sum(1 for p in pts if p[0] == x) for x in xs_u]
            ax.plot(
                xs_u,
                means,
                marker=marker,
                markersize=size,
                fillstyle="none",
                color=line.get_color(),
                linestyle="none" if categorical else "-",
                label=label or "mean over seeds",
            )
        else:
            ax.plot(
                [p[0] for p in pts],
                [p[1] for p in pts],
                marker=marker,
                markersize=size,
                fillstyle="none",
                linestyle="none" if categorical else "-",
                label=label or metric,
            )

    # A variant that did not complete (safety stop, failure) is no ordinary point: cross it out.
    stopped = [r for r in rows if r.get("status", "completed") != "completed" and r.get(metric) is not None]
    if stopped:
        sx = [drawn_at.get(r["index"], float(r[field]) if not categorical else 0.0) for r in stopped]
        reasons = sorted({str(r.get("status")) for r in stopped})
        ax.plot(sx, [float(r[metric]) for r in stopped], linestyle="none", marker="x", markersize=11,
                color="crimson", markeredgewidth=1.8, label=f"{'/'.join(reasons)} ({len(stopped)})")
    own_gates = [g for g in gates or [] if parse_condition(g["check"]).metric == metric]
    # Log scale when the values (and the thresholds, so the gate stays visible) span 100x.
    values = [float(r[metric]) for r in rows if r.get(metric) is not None]
    values += [parse_condition(g["check"]).threshold for g in own_gates]
    if values and min(values) > 0 and max(values) / min(values) >= 100:
        ax.set_yscale("log")
    for k, gate in enumerate(own_gates):
        cond = parse_condition(gate["check"])
        if ax.get_yscale() == "log" and cond.threshold <= 0:
            continue
        where = ", ".join(f"{_short(k)}={_text(v)}" for k, v in gate["when"].items())
        ax.axhline(
            cond.threshold,
            linestyle=_GATE_STYLES[k % len(_GATE_STYLES)],
            color="crimson",
            linewidth=1.2,
            label=f"gate {cond.op} {cond.threshold:g}" + (f" ({where})" if where else ""),
        )
    if categorical:
        ticks = [textwrap.fill(c, LEGEND_CHARS, break_long_words=True) for c in categories]
        long_ticks = len(categories) > 2 and max(len(c) for c in categories) > 12
        ax.set_xticks(range(len(categories)), ticks, rotation=30 if long_ticks else 0,
                      ha="right" if long_ticks else "center", fontsize=8 if long_ticks else None)
        ax.set_xlim(-0.5, len(categories) - 0.5)
    else:
        numbers = [float(x) for x in xs if x is not None]
        if min(numbers) > 0 and max(numbers) / min(numbers) >= 50:
            ax.set_xscale("log")
        distinct = sorted(set(numbers))
        if len(distinct) <= 8:
            ax.set_xticks(distinct, _tick_labels(distinct))
            ax.minorticks_off()
    if metric_unit(metric) == "samples":
        from matplotlib.ticker import MaxNLocator

        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        if values and min(values) >= 0:
            ax.set_ylim(bottom=-0.05 * max(1.0, max(values)), top=1.1 * max(1.0, max(values)))
    ax.set_xlabel(f"{field} (λu) [1/N absolute, s/N incremental]" if field == "controller.input_weight" else field)
    ax.set_ylabel(metric_label(metric))
    heading = f"{title}: " if title else ""
    notes = []
    if seeds_varied:
        n_seeds = len({_text(r.get(SEED_FIELD)) for r in rows})
        notes.append(f"markers: {n_seeds} seeds, line: their mean")
    if missing:
        notes.append(f"{missing} variants without a value")
    note = f"  ({'; '.join(notes)})" if notes else ""
    fit_text(fig, ax.set_title(f"{heading}{metric}\nagainst {field}{note}", fontsize=10), 0.6)
    ax.grid(True, which="major", alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        # Beside the axes (constrained layout makes room); long labels wrapped so the axes keep theirs.
        legend_title = textwrap.fill(_short(others[0]), LEGEND_CHARS) if len(others) == 1 else None
        ax.legend(
            handles,
            [textwrap.fill(label, LEGEND_CHARS, break_long_words=True) for label in labels],
            loc="upper left",
            bbox_to_anchor=(1.02, 1.0),
            fontsize=8,
            frameon=False,
            title=legend_title,
            title_fontsize=8,
        )
    return fig


def varies(rows: list[dict[str, Any]], metric: str) -> bool:
    """Tell whether ``metric`` takes more than one value over the rows (equal to 1e-9 relative).

    Examples
    --------
    >>> varies([{"m": 3}, {"m": 3.0}, {"m": None}], "m"), varies([{"m": 0.1}, {"m": 0.2}], "m")
    (False, True)
    """
    values = [float(r[metric]) for r in rows if _is_number(r.get(metric)) and math.isfinite(float(r[metric]))]
    if len(values) < 2:
        return False
    return max(values) - min(values) > 1e-9 * max(1e-300, max(abs(v) for v in values))


def write_sweep_figures(rows: list[dict[str, Any]], manifest: dict[str, Any], out_dir: Path) -> list[Path]:
    """Write one PNG per gated metric and varied field into ``out_dir``; return the paths.

    With no gates the figures show :data:`DEFAULT_METRIC`. A sweep with no field taking two
    values gets no figures, nor does a metric with one value in every variant.
    """
    varied = list(manifest.get("varied_fields", []))
    gates = manifest.get("gates", [])
    metrics: list[str] = []
    for gate in gates:
        metric = parse_condition(gate["check"]).metric
        if metric not in metrics:
            metrics.append(metric)
    if not rows or not varied:
        return []
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for metric in metrics or [DEFAULT_METRIC]:
        if not varies(rows, metric):
            continue  # a flat line says nothing; gates.md still reports the gate
        for field in varied:
            fig = sweep_figure(rows, metric, field, varied, gates, title=manifest.get("sweep", ""))
            path = out_dir / _SAFE.sub("-", f"{metric}-vs-{field}.png")
            with replacing(path) as tmp:
                fig.savefig(tmp, format="png", bbox_inches="tight")
            paths.append(path)
    return paths
