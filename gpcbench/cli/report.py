"""``gpcbench report``: figures from logged runs (:func:`gpcbench.report.write_report`)."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Annotated

import typer


def report(
    run_dirs: Annotated[list[str], typer.Argument(
        metavar="RUN_DIR", help="Run directories (or their run.mcap files); paths or URLs (s3://...).")],
    out: Annotated[str | None, typer.Option(
        "--out", help="Report folder, a path or a URL (default: RUN_DIR/figures for one run, "
        "reports/<UTC stamp> for several).")] = None,
    formats: Annotated[str, typer.Option(
        "--format", help="Figure formats, comma-separated: png, svg, pdf.")] = "png",
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Draw figures from logged runs (run.mcap, metrics.json) and write report.md and metrics.csv."""
    from gpcbench.cli.progress import bar
    from gpcbench.report import write_report
    from gpcbench.storage import is_remote

    local = not any(is_remote(d) for d in run_dirs) and not (out is not None and is_remote(out))
    if local and run_dirs and all(_is_plan_dir(Path(d)) for d in run_dirs):
        _plan_report([Path(d) for d in run_dirs], out)
        return
    if local:
        with bar("report", 3, quiet) as shown:
            result = write_report([Path(d) for d in run_dirs], out=out, formats=formats,
                                  progress=shown.stage if shown else None)
        where = str(result.index)
    else:
        with tempfile.TemporaryDirectory(prefix="gpcbench-report-") as tmp:
            result, where = _remote_report(run_dirs, out, formats, Path(tmp))
    n = sum(len(files) for files in result.figures.values())
    typer.echo(f"report: {where} ({n} figures, metrics.csv, {len(result.runs)} run"
               f"{'s' if len(result.runs) != 1 else ''})")


def _is_plan_dir(path: Path) -> bool:
    """Tell whether `path` is a ``gpcbench plan`` directory (plan.json, plan.mcap) or its plan.mcap."""
    folder = path.parent if path.name == "plan.mcap" else path
    return (folder / "plan.json").is_file() and (folder / "plan.mcap").is_file()


def _plan_report(plan_dirs: list[Path], out: str | None) -> None:
    """Redraw the figures of plan directories (``gpcbench plan``'s own, :func:`write_plan_figures`).

    One plan: into ``--out`` or its ``figures/``; several: one sub-folder of ``--out`` each.
    """
    from gpcbench.plan.figures import write_plan_figures

    folders = [d.parent if d.name == "plan.mcap" else d for d in plan_dirs]
    for folder in folders:
        target = None if out is None else Path(out) / folder.name if len(folders) > 1 else Path(out)
        files = write_plan_figures(folder, target)
        names = ", ".join(f.name for f in files if f.suffix == ".png")
        typer.echo(f"plan report: {files[0].parent} ({names}; plan.json, trajectory.csv)")


def _remote_report(run_dirs: list[str], out: str | None, formats: str, tmp: Path):
    """Download the runs behind URLs, draw locally, publish the report folder where it belongs.

    One run behind a URL and no ``--out``: the figures go to ``RUN_DIR/figures`` in the same
    store, published complete or absent (:mod:`gpcbench.storage`).
    """
    from gpcbench.errors import RunLogError
    from gpcbench.report import write_report
    from gpcbench.storage import Store, is_remote

    local: list[Path] = []
    for i, d in enumerate(run_dirs):
        if not is_remote(d):
            local.append(Path(d))
            continue
        store = Store(d, "report")
        store.check()
        try:
            local.append(store.download("", tmp / "runs" / str(i) / d.rstrip("/").rsplit("/", 1)[-1]))
        except ValueError as exc:
            raise RunLogError(str(exc)) from None
    target: tuple[Store, str] | None = None
    if out is not None and is_remote(out):
        parent, _, name = out.rstrip("/").rpartition("/")
        target = (Store(parent), name)
    elif out is None and len(run_dirs) == 1:
        target = (Store(run_dirs[0]), "figures")
    if target is None:
        result = write_report(local, out=out, formats=formats)
        return result, str(result.index)
    target[0].check()
    result = write_report(local, out=tmp / "report", formats=formats)
    target[0].publish_dir(target[1], tmp / "report", replace=True)
    return result, f"{target[0].url}/{target[1]}/{result.index.name}"
