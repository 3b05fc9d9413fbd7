"""``gpcbench report``: figures from logged runs (:func:`gpcbench.report.write_report`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def report(
    run_dirs: Annotated[list[Path], typer.Argument(
        metavar="RUN_DIR", help="Run directories (or their run.mcap files).")],
    out: Annotated[Path | None, typer.Option(
        "--out", help="Report folder (default: RUN_DIR/figures for one run, "
        "reports/<UTC stamp> for several).")] = None,
    formats: Annotated[str, typer.Option(
        "--format", help="Figure formats, comma-separated: png, svg, pdf.")] = "png",
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Draw figures from logged runs (run.mcap, metrics.json) and write report.md and metrics.csv."""
    from gpcbench.cli.progress import bar
    from gpcbench.report import write_report

    with bar("report", 3, quiet) as shown:
        result = write_report(run_dirs, out=out, formats=formats, progress=shown.stage if shown else None)
    n = sum(len(files) for files in result.figures.values())
    typer.echo(f"report: {result.index} ({n} figures, metrics.csv, {len(result.runs)} run"
               f"{'s' if len(result.runs) != 1 else ''})")
