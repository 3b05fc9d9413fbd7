"""The report's text files: ``report.md`` (the one file to open) and ``metrics.csv``.

``report.md`` names the runs, shows the figures (relative links, so the folder can be moved or
attached to a CI job) and the metrics side by side, one column per run, the lowest value of a
row in bold when several runs are compared; for several runs also the config fields in which
they differ, and the warnings each run logged. ``metrics.csv`` has one row per run and one
column per metric (dotted keys as in metrics.json), for spreadsheets and pandas. Run
directories appear relative to the report folder.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from pathlib import Path

from gpcbench._files import replacing
from gpcbench._text import markdown_cell
from gpcbench.report.data import RunRecord, format_number

__all__ = ["metric_keys", "write_metrics_csv", "write_markdown", "config_differences"]

#: Leading columns of metrics.csv, before the dotted metric keys.
RUN_COLUMNS = ("run_id", "label", "controller", "status", "stop_reason", "run_dir")
#: Metrics where more is better (not bolded as the lowest).
_HIGHER_IS_BETTER = {"timing.realtime_factor"}
#: Config fields never listed as differences (they differ between any two runs).
_IGNORED_FIELDS = {"name", "description"}


def relative_dir(run: RunRecord, out: Path) -> str:
    """Return the run directory relative to the report folder (``..`` for ``RUN_DIR/figures``).

    Relative, so the links survive moving both together, and the rename of a run's temporary
    directory when the report is written at the end of ``gpcbench run``.
    """
    return Path(os.path.relpath(run.run_dir.resolve(), out.resolve())).as_posix()


def _flatten(tree: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[prefix + str(key)] = value
    return out


def metric_keys(runs: Sequence[RunRecord]) -> list[str]:
    """Dotted numeric metric keys over all runs, in metrics.json order."""
    keys: dict[str, None] = {}
    for run in runs:
        for key, value in _flatten(run.metrics).items():
            if key in {"status", "stop_reason", "controller"}:
                continue
            if value is None or isinstance(value, int | float):
                keys[key] = None
    return list(keys)


def _metric_values(run: RunRecord) -> dict[str, object]:
    return _flatten(run.metrics)


def write_metrics_csv(path: Path, runs: Sequence[RunRecord]) -> Path:
    """Write metrics.csv: one row per run, run columns then every metric key.

    Parameters
    ----------
    path : Path
        Output file.
    runs : sequence of RunRecord

    Returns
    -------
    Path
        ``path``.
    """
    keys = metric_keys(runs)
    out = path.parent
    with replacing(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow([*RUN_COLUMNS, *keys])
        for run in runs:
            values = _metric_values(run)
            row = [run.run_id, run.label, run.controller, run.status,
                   run.metrics.get("stop_reason") or "", relative_dir(run, out)]
            row += ["" if values.get(k) is None else repr(values[k]) for k in keys]
            writer.writerow(row)
    return path


def config_differences(runs: Sequence[RunRecord]) -> list[tuple[str, list[object]]]:
    """Config fields whose values differ between runs, with each run's value.

    Returns
    -------
    list of (str, list)
        Dotted field name and one value per run (``None`` where a run lacks the field).
    """
    flat = [_flatten(r.config) for r in runs]
    keys: dict[str, None] = {}
    for f in flat:
        keys.update(dict.fromkeys(f))
    out = []
    for key in keys:
        if key in _IGNORED_FIELDS:
            continue
        values = [f.get(key) for f in flat]
        if any(v != values[0] for v in values[1:]):
            out.append((key, values))
    return out


def _cell(value: object) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else str(value)
    return markdown_cell(value)  # the one escape of text in a Markdown table cell (gates.md too)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], align: str = "r") -> list[str]:
    sep = ["---"] + [("---:" if align == "r" else "---")] * (len(header) - 1)
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def _metrics_rows(runs: Sequence[RunRecord]) -> list[list[str]]:
    keys = metric_keys(runs)
    values = [_metric_values(r) for r in runs]
    rows = []
    for key in keys:
        cells = [values[i].get(key) for i in range(len(runs))]
        numbers = [v for v in cells if isinstance(v, int | float) and not isinstance(v, bool)
                   and math.isfinite(v)]
        best = _best(key, numbers) if len(runs) > 1 else None
        texts = [_cell(v) for v in cells]
        # Bold every cell within round-off of the best or reading the same (a tie is bold twice),
        # and nothing when every cell ties: there is no best.
        ties = [best is not None and isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                and (abs(v - best) <= _tolerance(numbers) or text == _cell(best))
                for v, text in zip(cells, texts, strict=True)]
        if all(ties):
            ties = [False] * len(ties)
        rows.append([f"`{key}`"] + [f"**{t}**" if tie else t for t, tie in zip(texts, ties, strict=True)])
    return rows


#: Below this magnitude (in a metric's own unit: mm, mrad, N, ...) a value is round-off of the
#: double arithmetic (1e-9 mm is a picometre), not a result to rank.
_ROUND_OFF = 1e-9
#: Values closer than this, relative to the largest, count as equal.
_RELATIVE_TIE = 1e-6


def _tolerance(numbers: Sequence[float]) -> float:
    return max(_ROUND_OFF, _RELATIVE_TIE * max(abs(v) for v in numbers))


def _best(key: str, numbers: Sequence[float]) -> float | None:
    """Return the value to bold in a row, or None.

    None for timing (machine noise, not a property of the controller), counts of samples, and
    rows whose values are all equal within round-off.
    """
    if len(numbers) < 2 or key.startswith(("timing.", "steps", "sample_time")):
        return None
    if max(numbers) - min(numbers) <= _tolerance(numbers):
        return None
    return max(numbers) if key in _HIGHER_IS_BETTER else min(numbers)


def _event_lines(runs: Sequence[RunRecord]) -> list[str]:
    lines = []
    for i, run in enumerate(runs):
        warnings = [e for e in run.events if int(e.get("level", 0) or 0) >= 3]
        for e in warnings[:20]:
            ts = e.get("timestamp", {})
            t = float(ts.get("sec", 0)) + float(ts.get("nsec", 0)) * 1e-9
            who = "" if len(runs) == 1 else f"run {i + 1}: "
            lines.append(f"- {who}t = {t:.2f} s: {e.get('message', '')}")
        if len(warnings) > 20:
            lines.append(f"- {len(warnings) - 20} more warnings in run {i + 1} (see /log)")
    return lines


def write_markdown(path: Path, runs: Sequence[RunRecord], figures: dict[str, list[Path]],
                   metrics_csv: Path) -> Path:
    """Write report.md: runs, figures, metrics side by side, differences and warnings.

    Parameters
    ----------
    path : Path
        Output file; figure and CSV links are relative to its folder.
    runs : sequence of RunRecord
    figures : dict of str to list of Path
        Saved files per figure stem (the first, PNG when made, is embedded).
    metrics_csv : Path
        The metrics CSV written beside it.

    Returns
    -------
    Path
        ``path``.
    """
    out = path.parent

    def rel(p: Path) -> str:
        try:
            return p.relative_to(out).as_posix()
        except ValueError:
            return p.as_posix()

    single = len(runs) == 1
    lines: list[str] = []
    if single:
        run = runs[0]
        lines += [f"# {run.label}", ""]
        m = run.metrics
        facts = [f"run `{run.run_id}`", f"controller `{run.controller or '?'}`",
                 f"status **{run.status}**"
                 + (f" ({m['stop_reason']})" if m.get("stop_reason") else ""),
                 f"{len(run.t)} samples of {run.sample_time * 1e3:g} ms "
                 f"({run.t[-1] - run.t[0] + run.sample_time:g} s)"]
        if run.meta.get("git_commit"):
            facts.append(f"gpcbench {run.meta.get('gpcbench_version', '?')} at git "
                         f"`{run.meta['git_commit'][:10]}`")
        lines += ["; ".join(facts) + ".", ""]
    else:
        lines += [f"# Comparison of {len(runs)} runs", ""]
        rows = [[str(i + 1), r.label, f"`{r.controller}`", r.status,
                 f"[{_cell(r.run_id)}]({relative_dir(r, out)})"] for i, r in enumerate(runs)]
        lines += _table(["#", "label", "controller", "status", "run directory"], rows, "l")
        lines.append("")
    lines += ["## Figures", ""]
    captions = {"overview": "Path, position error, desired rotation and rotation error (left); "
                            "drive forces and internal force (right)",
                "controller": "Controller step time against the sample-time deadline, time "
                              "per stage" + (", GPC criterion" if any(r.is_gpc for r in runs)
                                             else "")}
    for stem, files in figures.items():
        if not files:
            continue
        caption = captions.get(stem, stem)
        lines.append(f"![{caption}]({rel(files[0])})")
        other = ", ".join(f"[{p.suffix[1:].upper()}]({rel(p)})" for p in files[1:])
        lines += ["", f"*{caption}.*" + (f" Also as {other}." if other else ""), ""]
    lines += ["## Metrics", ""]
    if not any(r.metrics for r in runs):
        lines += ["No metrics.json found.", ""]
    else:
        header = ["metric", *([runs[0].label] if single else
                              [f"({i + 1}) {r.label}" for i, r in enumerate(runs)])]
        lines += _table(header, _metrics_rows(runs))
        note = "" if single else " Bold: the lowest value of the row (highest realtime factor)."
        lines += ["", f"Also as [{metrics_csv.name}]({rel(metrics_csv)}).{note}", ""]
        missing = [r.run_id for r in runs if not r.metrics]
        if missing:
            lines += [f"No metrics.json in: {', '.join(missing)}.", ""]
    if not single:
        diffs = config_differences(runs)
        lines += ["## Config differences", ""]
        if diffs:
            rows = [[f"`{key}`", *("–" if v is None else _cell(format_number(v))
                                   for v in values)] for key, values in diffs]
            lines += _table(["field", *(f"({i + 1})" for i in range(len(runs)))], rows, "l")
        else:
            lines.append("The runs have the same config (apart from name and description).")
        lines.append("")
    events = _event_lines(runs)
    if events:
        lines += ["## Warnings logged during the run" + ("" if single else "s"), "", *events, ""]
    with replacing(path) as tmp:
        tmp.write_text("\n".join(lines), encoding="utf-8")
    return path
