"""The ``gpcbench`` command line: a thin Typer layer over the library.

Exit codes: 0 done, 1 the run failed or was stopped (safety, signal), 2 bad
input. Errors are one line on stderr; ``--debug`` shows tracebacks. Heavy
modules are imported inside the commands so ``gpcbench --help`` is fast.
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

app = typer.Typer(
    name="gpcbench",
    help="Predictive control experiments for redundantly actuated parallel robots.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

_state = {"debug": False}

SetOption = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override a config field: --set controller.prediction_horizon=20 (repeatable)."),
]


def _fail(message: str, code: int = 2) -> typer.Exit:
    typer.echo(f"gpcbench: error: {message}", err=True)
    return typer.Exit(code)


def _handle(exc: BaseException) -> typer.Exit:
    """Map a library exception to a one-line message and an exit code."""
    from gpcbench.errors import ConfigError, GpcbenchError, RunLogError

    if _state["debug"]:
        raise exc
    if isinstance(exc, ConfigError | RunLogError):
        return _fail(str(exc), 2)
    if isinstance(exc, GpcbenchError):
        return _fail(str(exc), 1)
    raise exc


@app.callback()
def _main(
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks on errors.")] = False,
) -> None:
    """Predictive control experiments for redundantly actuated parallel robots."""
    _state["debug"] = debug


def _load(config: Path | None, overrides: list[str] | None):
    from gpcbench.config import default_config, load_config

    if config is None:
        return default_config(overrides or [])
    return load_config(config, overrides or [])


class _StopFlag:
    """SIGINT/SIGTERM set a flag the loop polls; a second signal aborts at once."""

    def __init__(self) -> None:
        self.requested = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _StopFlag:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handler)
        return self

    def _handler(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

    def __call__(self) -> bool:
        return self.requested


def _metrics_table(metrics: dict, title: str):
    from rich.table import Table

    table = Table(title=title, show_header=True, header_style="bold")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for group in ("tracking", "effort", "timing"):
        for key, value in metrics.get(group, {}).items():
            shown = "-" if value is None else (f"{value:.4g}" if isinstance(value, float) else str(value))
            table.add_row(f"{group}.{key}", shown)
    return table


@app.command()
def run(
    config: Annotated[
        Path | None, typer.Argument(help="Experiment YAML; omitted: the built-in paper incremental GPC.")
    ] = None,
    out: Annotated[Path, typer.Option("--out", help="Parent folder of the run directory.")] = Path("runs"),
    set_: SetOption = None,
    name: Annotated[str | None, typer.Option("--name", help="Run name (default: the config's name).")] = None,
    report: Annotated[bool, typer.Option("--report/--no-report", help="Draw the figures at the end.")] = True,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar or table.")] = False,
) -> None:
    """Run one closed-loop experiment and write its run directory."""
    from rich.console import Console

    try:
        cfg = _load(config, set_)
        from gpcbench.experiment import run_experiment
        from gpcbench.log.rundir import check_run_name

        check_run_name(name or cfg.name)
        console = Console(stderr=True)
        n_steps = int(round(cfg.total_time / cfg.simulation.sample_time))
        with _StopFlag() as stop:
            if quiet:
                result = run_experiment(cfg, out, name=name, argv=sys.argv, should_stop=stop, report=report)
            else:
                from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

                columns = (TextColumn("[bold]{task.description}"), BarColumn(),
                           TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(), TimeRemainingColumn())
                with Progress(*columns, console=console, transient=True) as bar:
                    task = bar.add_task(f"{cfg.name}", total=n_steps)

                    def progress(rec) -> None:
                        if rec.k % 25 == 0 or rec.k == n_steps - 1:
                            bar.update(task, completed=rec.k + 1)

                    result = run_experiment(cfg, out, name=name, argv=sys.argv, progress=progress,
                                            should_stop=stop, report=report)
    except Exception as exc:  # noqa: BLE001 - mapped to exit codes in one place
        raise _handle(exc) from None
    m = result.metrics
    if not quiet:
        Console().print(_metrics_table(m, f"{m['controller']}: {result.status}"))
    typer.echo(f"run directory: {result.run_dir}")
    typer.echo(f"status: {result.status}" + (f" ({m['stop_reason']})" if m.get("stop_reason") else ""))
    if result.status != "completed":
        raise typer.Exit(1)


@app.command()
def validate(
    configs: Annotated[list[Path], typer.Argument(help="Config files to check.")],
    set_: SetOption = None,
) -> None:
    """Check configs (schema and cross-field rules); run nothing."""
    from gpcbench.config import load_config
    from gpcbench.errors import ConfigError

    bad = 0
    for path in configs:
        try:
            load_config(path, set_ or [])
            typer.echo(f"{path}: ok")
        except ConfigError as exc:
            typer.echo(f"gpcbench: error: {exc}", err=True)
            bad += 1
    if bad:
        raise typer.Exit(2)


@app.command()
def schema() -> None:
    """Print the JSON Schema of the experiment config (for editors)."""
    import json

    from gpcbench.config import json_schema

    typer.echo(json.dumps(json_schema(), indent=2))


# --------------------------------------------------------------------------- sweep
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
app.add_typer(sweep_app, name="sweep")


def _gate_table(result):
    from rich.markup import escape
    from rich.table import Table

    from gpcbench.sweep.summary import condition_text, format_number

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
    for row in result.failed_rows:
        reason = f" ({row['stop_reason']})" if row["stop_reason"] else ""
        typer.echo(f"variant {row['name']}: {row['status']}{reason}")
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
            bar.console.print(escape(text))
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
    out: Annotated[Path | None, typer.Option(
        "--out", help="Sweep directory (default runs/sweeps/<sweep name>).")] = None,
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
    dry_run: Annotated[bool, typer.Option(
        "--dry-run", help="List the variants (index, name, overrides) and exit.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Run every variant of a sweep file; write summary.csv/json, figures and the gate report.

    Exit 0 when every gate passes and every variant completed, 1 otherwise, 2 on bad input.
    """
    from rich.console import Console

    try:
        from gpcbench.errors import ConfigError
        from gpcbench.sweep import (
            format_overrides,
            load_sweep,
            parse_shard,
            run_sweep,
            select_shard,
        )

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
                typer.echo(f"{v.index:4d}  {v.name}  {format_overrides(v.overrides)}")
            for gate, indices in zip(plan.gates, plan.gate_variants, strict=True):
                typer.echo(f"gate: {gate.label} ({len(indices)} variants)")
            return

        def run(on_start=None, on_result=None):
            return run_sweep(plan, out, workers=workers, executor=executor, scheduler=scheduler,
                             shard=shard_spec, resume=resume, on_start=on_start,
                             on_result=on_result)

        result = run() if quiet else _sweep_progress(Console(stderr=True), plan, run)
    except Exception as exc:  # noqa: BLE001 - mapped to exit codes in one place
        raise _handle(exc) from None
    resumed = f", {len(result.skipped)} resumed" if result.skipped else ""
    heading = f"sweep {plan.name} ({len(result.ran)} ran{resumed}, {result.wall_time_s:.1f} s)"
    _print_sweep_result(result, heading)
    raise typer.Exit(result.exit_code)


@sweep_app.command("merge")
def sweep_merge(
    dirs: Annotated[list[Path], typer.Argument(help="Sweep directories (shards) of one sweep.")],
    out: Annotated[Path, typer.Option("--out", help="Merged sweep directory.")],
) -> None:
    """Combine shard outputs into one summary, figures and gate report (exit 1 if a gate fails)."""
    try:
        from gpcbench.sweep import merge_sweeps

        result = merge_sweeps(dirs, out)
    except Exception as exc:  # noqa: BLE001 - mapped to exit codes in one place
        raise _handle(exc) from None
    _print_sweep_result(result, f"merged {len(dirs)} directories")
    raise typer.Exit(result.exit_code)


@app.command()
def plan(
    config: Annotated[Path | None, typer.Argument(
        help="Config with a plan section; omitted: the built-in robot and the default plan.")] = None,
    out: Annotated[Path, typer.Option("--out", help="Parent folder of the plan directory.")] = Path("runs"),
    set_: SetOption = None,
    name: Annotated[str | None, typer.Option("--name", help="Name (default: the config's name).")] = None,
) -> None:
    """Plan a quadratically-optimal trajectory (paper §3.3) and write trajectory.csv, plan.mcap, figures."""
    try:
        from gpcbench.errors import ConfigError

        cfg = _load(None, ["name=default", "plan={}", *(set_ or [])]) if config is None else _load(config, set_)
        if cfg.plan is None:
            raise ConfigError(f"{config}: no plan section (add e.g. plan: {{start: [-0.08, -0.08, 0], "
                              "end: [0.08, 0.08, 0.087], duration: 2.0}})")
        from gpcbench.plan.run import run_plan

        result = run_plan(cfg, out, name=name, argv=sys.argv)
    except Exception as exc:  # noqa: BLE001 - mapped to exit codes in one place
        raise _handle(exc) from None
    s = result.summary
    typer.echo(f"plan directory: {result.plan_dir}")
    typer.echo(f"terminal miss {s['terminal']['position_miss_mm']:.3g} mm, "
               f"{s['terminal']['rotation_miss_mrad']:.3g} mrad; max drive force "
               f"{s['effort']['drive_force_max_N']:.1f} N (limit {s['effort']['drive_force_limit_N']:g} N); "
               f"N {s['horizons']['schedule']}")
    for warning in ([] if s["effort"]["within_limit"] else ["planned drive forces exceed the limit"]) + (
            [] if s["path"]["inside_workspace"] else ["the planned path leaves the workspace"]):
        typer.echo(f"gpcbench: warning: {warning}", err=True)


@app.command()
def report(
    run_dirs: Annotated[list[Path], typer.Argument(
        metavar="RUN_DIR", help="Run directories (or their run.mcap files).")],
    out: Annotated[Path | None, typer.Option(
        "--out", help="Report folder (default: RUN_DIR/figures for one run, "
        "reports/<UTC stamp> for several).")] = None,
    formats: Annotated[str, typer.Option(
        "--format", help="Figure formats, comma-separated: png, svg, pdf.")] = "png",
) -> None:
    """Draw figures from logged runs (run.mcap, metrics.json) and write report.md and metrics.csv."""
    try:
        from gpcbench.report import write_report

        result = write_report(run_dirs, out=out, formats=formats)
    except Exception as exc:  # noqa: BLE001 - mapped to exit codes in one place
        raise _handle(exc) from None
    n = sum(len(files) for files in result.figures.values())
    typer.echo(f"report: {result.index} ({n} figures, metrics.csv, {len(result.runs)} run"
               f"{'s' if len(result.runs) != 1 else ''})")


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("gpcbench: interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":  # pragma: no cover
    main()
