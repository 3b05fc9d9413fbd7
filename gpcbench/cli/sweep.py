"""``gpcbench sweep``: parameter sweeps (:func:`gpcbench.sweep.run_sweep`, :func:`~gpcbench.sweep.merge_sweeps`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


class _SweepGroup(typer.core.TyperGroup):
    """``gpcbench sweep SWEEP.yaml`` means ``gpcbench sweep run SWEEP.yaml``: run is the default."""

    def parse_args(self, ctx, args):
        if args and args[0] not in self.commands and args[0] not in ctx.help_option_names:
            args = ["run", *args]
        return super().parse_args(ctx, args)


sweep_app = typer.Typer(
    cls=_SweepGroup,
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,
    help="Parameter sweeps: run a sweep file (default sub-command) or merge shard outputs.\n\n"
    "'gpcbench sweep SWEEP.yaml' is short for 'gpcbench sweep run SWEEP.yaml'; "
    "'gpcbench sweep merge DIR... --out DIR' combines the directories of sweep shards.",
)


def _gate_table(result):
    from rich.markup import escape as rich_escape
    from rich.table import Table

    from gpcbench._text import printable
    from gpcbench.sweep.summary import condition_text, format_number

    def escape(text: str) -> str:
        return rich_escape(printable(text))

    table = Table(title="gates", show_header=True, header_style="bold")
    table.add_column("gate", overflow="fold")
    table.add_column("checked", justify="right")
    table.add_column("result", no_wrap=True)
    table.add_column("worst", justify="right")
    table.add_column("at variant", justify="right")
    for g in result.gates:
        style = {"pass": "green", "fail": "bold red"}.get(g["status"], "yellow")
        detail = ", ".join(f"{g[k]} {k}" for k in ("failed", "missing") if g[k])
        shown = f"[{style}]{g['status'].upper()}[/]" + (f" ({detail})" if detail else "")
        worst = "-" if g["worst_index"] is None else f"{g['worst_index']:03d}"
        value = format_number(g["worst_value"])
        label, condition = escape(g["gate"]), condition_text(g)
        if g["gate"] != condition:  # a named gate: show its condition under the name
            label += f"\n[dim]{escape(condition)}[/]"
        table.add_row(label, str(g["checked"]), shown, value, worst)
    return table


def _print_sweep_result(result, heading: str) -> None:
    from rich.console import Console

    if result.gates:
        Console().print(_gate_table(result))
    else:
        typer.echo("no gates")
    from gpcbench._text import printable

    for row in result.failed_rows:
        reason = f" ({row['stop_reason']})" if row["stop_reason"] else ""
        typer.echo(printable(f"variant {row['name']}: {row['status']}{reason}"))
    done = len(result.rows) - len(result.failed_rows)
    verdict = "passed" if result.gates_passed else "FAILED"
    typer.echo(f"{heading}: {done}/{len(result.rows)} variants completed, gates {verdict}")
    typer.echo(f"sweep directory: {result.out} (summary.csv, summary.json, gates.md, figures/)")


def _sweep_progress(console, plan, run):
    """Call ``run(on_start, on_result)`` under a Rich progress bar over the variants."""
    from rich.markup import escape
    from rich.progress import (
        BarColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from gpcbench._text import printable

    columns = (TextColumn("[bold]{task.description}"), BarColumn(),
               TextColumn("{task.completed}/{task.total}"),
               TextColumn("{task.fields[failed]} failed"), TimeElapsedColumn(), TextColumn("eta"),
               TimeRemainingColumn())
    # The bar appears once the sweep starts, so a bad-input error stays one line.
    bar = Progress(*columns, console=console)
    task = bar.add_task(f"sweep {plan.name}", total=None, failed=0)
    started: list[bool] = []

    def on_start(n_run: int, n_skipped: int) -> None:
        if n_skipped:
            console.print(f"resuming: {n_skipped} variants already completed")
        bar.update(task, total=n_run)
        bar.start()
        started.append(True)

    def on_result(row: dict) -> None:
        if row["status"] != "completed":
            text = f"variant {row['name']}: {row['status']} ({row['stop_reason']})"
            bar.console.print(escape(printable(text)))
            bar.update(task, failed=bar.tasks[task].fields["failed"] + 1)
        bar.advance(task)

    try:
        return run(on_start, on_result)
    finally:
        if started:
            bar.stop()


@sweep_app.command("run")
def sweep_run(
    sweep_file: Annotated[Path, typer.Argument(help="Sweep YAML: base, set, grid, zip, seeds, gates.")],
    out: Annotated[str | None, typer.Option(
        "--out", help="Sweep directory, a path or a URL such as s3://bucket/prefix "
        "(default runs/sweeps/<sweep name>).")] = None,
    workers: Annotated[int | None, typer.Option(
        "--workers", help="Parallel runs (default: the CPU count).")] = None,
    executor: Annotated[str, typer.Option(
        "--executor", help="local (process pool) or dask.")] = "local",
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="Dask scheduler, e.g. tcp://host:8786 (default: a LocalCluster).")
    ] = None,
    shard: Annotated[str | None, typer.Option(
        "--shard", help="Run shard i of n (1-based): index % n == i - 1.")] = None,
    resume: Annotated[bool, typer.Option(
        "--resume", help="Skip variants already completed in --out.")] = False,
    artefacts: Annotated[str, typer.Option(
        "--artefacts", help="What each variant's run directory keeps: metrics (config, meta, metrics.json), "
        "run (also run.mcap) or figures (also its figures, drawn on the worker).")] = "run",
    dry_run: Annotated[bool, typer.Option(
        "--dry-run", help="List the variants (index, name, overrides) and exit.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Run every variant of a sweep file; write summary.csv/json, figures and the gate report.

    Exit 0 when every gate passes and every variant completed, 1 otherwise, 2 on bad input.
    """
    from rich.console import Console

    from gpcbench._text import printable
    from gpcbench.errors import ConfigError
    from gpcbench.sweep import format_overrides, load_sweep, parse_shard, run_sweep, select_shard

    if executor not in ("local", "dask"):
        raise ConfigError(f"--executor {executor!r}: expected local or dask")
    shard_spec = parse_shard(shard) if shard is not None else None
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers {workers}: must be at least 1")
    plan = load_sweep(sweep_file)
    if dry_run:
        chosen = select_shard(plan.variants, shard_spec)
        where = f" (shard {shard}: {len(chosen)})" if shard_spec else ""
        typer.echo(f"sweep {plan.name}: {len(plan.variants)} variants{where}")
        for v in chosen:
            typer.echo(printable(f"{v.index:4d}  {v.name}  {format_overrides(v.overrides)}"))
        for gate, indices in zip(plan.gates, plan.gate_variants, strict=True):
            typer.echo(printable(f"gate: {gate.label} ({len(indices)} variants)"))
        return

    def run(on_start=None, on_result=None):
        return run_sweep(plan, out, workers=workers, executor=executor, scheduler=scheduler,
                         shard=shard_spec, resume=resume, on_start=on_start,
                         on_result=on_result, artefacts=artefacts)

    result = run() if quiet else _sweep_progress(Console(stderr=True), plan, run)
    resumed = f", {len(result.skipped)} resumed" if result.skipped else ""
    heading = f"sweep {plan.name} ({len(result.ran)} ran{resumed}, {result.wall_time_s:.1f} s)"
    _print_sweep_result(result, heading)
    raise typer.Exit(result.exit_code)


@sweep_app.command("merge")
def sweep_merge(
    dirs: Annotated[list[str], typer.Argument(help="Sweep directories (shards) of one sweep: paths or URLs.")],
    out: Annotated[str, typer.Option("--out", help="Merged sweep directory (a path or a URL).")],
) -> None:
    """Combine shard outputs into one summary, figures and gate report (exit 1 if a gate fails)."""
    from gpcbench.sweep import merge_sweeps

    result = merge_sweeps(list(dirs), out)
    _print_sweep_result(result, f"merged {len(dirs)} directories")
    raise typer.Exit(result.exit_code)
