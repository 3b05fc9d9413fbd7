"""Reports of logged runs: figures, metrics tables and one ``report.md`` to open.

A report is made from each run's ``run.mcap`` and ``metrics.json`` only, so any old run can
be re-plotted. One run gets the paper's Fig. 5/6 layout (path, position error, desired
rotation, rotation error; the four drive forces) plus the controller's step time against the
sample time and, for GPC, the cost; several runs are overlaid, one colour per run, with their
metrics side by side.

Modules: :mod:`~gpcbench.report.data` (loading), :mod:`~gpcbench.report.figures` (matplotlib
figures, returned unsaved), :mod:`~gpcbench.report.document` (report.md, metrics.csv).

Examples
--------
Report the run directory shipped with the tests into a temporary folder:

>>> import tempfile
>>> from gpcbench.report import write_report
>>> report = write_report(["tests/data/golden-run"], out=tempfile.mkdtemp())
>>> report.index.name
'report.md'
>>> [path.name for path in report.figures["overview"]]
['overview.png']
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from matplotlib.figure import Figure

from gpcbench._files import replacing
from gpcbench.errors import ConfigError
from gpcbench.report.data import RunRecord, load_run, load_runs, run_label
from gpcbench.report.document import write_markdown, write_metrics_csv
from gpcbench.report.figures import build_figures, controller_figure, figure_builders, overview_figure
from gpcbench.report.stability import LoopCurve, stability_figure

__all__ = ["FORMATS", "Report", "RunRecord", "build_figures", "controller_figure",
           "default_out", "load_run", "load_runs", "overview_figure", "parse_formats",
           "run_label", "save_figure", "stability_figure", "write_report", "write_stability_figure"]

#: Figure formats ``--format`` accepts.
FORMATS = ("png", "svg", "pdf")
#: Resolution of the PNG files [dots per inch].
PNG_DPI = 130


@dataclass
class Report:
    """What :func:`write_report` wrote.

    Attributes
    ----------
    out : Path
        The report folder.
    index : Path
        ``report.md``, the file to open.
    metrics_csv : Path
        One row per run.
    figures : dict of str to list of Path
        Saved files per figure (``overview``, ``controller``, and ``stability`` for an analysed run),
        in the order of ``formats``.
    runs : list of RunRecord
        The runs, as loaded.
    """

    out: Path
    index: Path
    metrics_csv: Path
    figures: dict[str, list[Path]] = field(default_factory=dict)
    runs: list[RunRecord] = field(default_factory=list)


def parse_formats(formats: str | Iterable[str]) -> tuple[str, ...]:
    """``"png,svg"`` or ``["png", "svg"]`` as a checked tuple of formats.

    Raises
    ------
    ConfigError
        A format is not one of :data:`FORMATS`, or none is given.
    """
    items = formats.split(",") if isinstance(formats, str) else list(formats)
    out = tuple(dict.fromkeys(f.strip().lower().lstrip(".") for f in items if f.strip()))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        shown = ", ".join(bad) if bad else "(empty)"
        raise ConfigError(f"--format {shown}: expected a comma-separated list of "
                          f"{', '.join(FORMATS)}")
    return out


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Save a figure atomically in the format its suffix names (one of :data:`FORMATS`).

    Raises
    ------
    ConfigError
        The suffix is not a known format.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ConfigError(f"{path}: expected a figure file ending in {', '.join('.' + f for f in FORMATS)}")
    # No creation date in SVG/PDF: the same run gives the same file.
    meta = {"Date": None} if fmt in ("svg", "pdf") else {}
    with replacing(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=PNG_DPI, metadata=meta)
    return path


def write_stability_figure(record: dict, label: str, path: str | Path) -> Path:
    """Draw the Bode/Nyquist figure of one loop record (``gpcbench analyze --figure``) and save it.

    Parameters
    ----------
    record : dict
        :meth:`gpcbench.analysis.LoopAnalysis.record`, as a run's ``loop.json`` holds it.
    label : str
        What the loop is (the config's name or the run's label).
    path : str or Path
        Output file; its suffix picks the format.

    Returns
    -------
    Path
    """
    fig = stability_figure([LoopCurve(label, record)], f"{label}: linearized loop broken at the drive inputs")
    return save_figure(fig, path)


def default_out(run_dirs: Sequence[str | Path], reports_root: str | Path = "reports") -> Path:
    """Where a report goes by default.

    One run: ``RUN_DIR/figures``. Several: ``reports/<UTC %Y%m%d-%H%M%S>`` (``-2``, ``-3``, ...
    if that folder exists), so successive comparisons never overwrite each other.
    """
    if len(run_dirs) == 1:
        path = Path(run_dirs[0])
        return (path if path.is_dir() else path.parent) / "figures"
    from gpcbench.log.rundir import utc_stamp

    base = Path(reports_root) / utc_stamp()
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


def write_report(
    run_dirs: Sequence[str | Path],
    out: str | Path | None = None,
    formats: str | Iterable[str] = ("png",),
    progress: Callable[[str, int, int], None] | None = None,
) -> Report:
    """Draw the figures of one or several runs and write report.md and metrics.csv.

    Parameters
    ----------
    run_dirs : sequence of str or Path
        Run directories (or their run.mcap files). One: the detailed single-run report;
        several: overlays, one colour per run, and the metrics side by side.
    out : str or Path, optional
        Report folder; default :func:`default_out`. Created if needed; files of an earlier
        report there are replaced.
    formats : str or iterable of str
        Figure formats, from :data:`FORMATS` (``"png,svg"`` works too).
    progress : callable, optional
        Called as ``progress(figure_stem, done, total)`` before each figure is drawn, and with
        ``done == total`` at the end (a progress bar; drawing takes about a second per figure).

    Returns
    -------
    Report

    Raises
    ------
    RunLogError
        A run directory or its run.mcap is missing, truncated or corrupt.
    ConfigError
        An unknown format, or ``out`` cannot be created.
    """
    fmts = parse_formats(formats)
    run_dirs = list(run_dirs)
    runs = load_runs(run_dirs)
    out_dir = Path(out) if out is not None else default_out(run_dirs)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {out_dir}: cannot create the report folder "
                          f"({exc.strerror or exc})") from None
    saved: dict[str, list[Path]] = {}
    builders = figure_builders(runs)
    for i, (stem, build) in enumerate(builders.items()):
        if progress is not None:
            progress(stem, i, len(builders))
        fig = build()
        saved[stem] = [save_figure(fig, out_dir / f"{stem}.{fmt}") for fmt in fmts]
        # A figure is a web of reference cycles (artists <-> axes <-> canvas and its pixel
        # buffer): collected now, so that the figures of a report are not all held at once.
        del fig
        gc.collect()
    if progress is not None:
        progress("report.md", len(builders), len(builders))
    csv_path = write_metrics_csv(out_dir / "metrics.csv", runs)
    index = write_markdown(out_dir / "report.md", runs, saved, csv_path)
    return Report(out=out_dir, index=index, metrics_csv=csv_path, figures=saved, runs=runs)
