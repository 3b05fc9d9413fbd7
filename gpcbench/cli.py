"""The ``gpcbench`` command line: a thin Typer layer over the library.

Exit codes: 0 done, 1 the run failed or was stopped (safety, signal), 2 bad
input. Errors are one line on stderr; ``--debug`` shows tracebacks. Heavy
modules are imported inside the commands so ``gpcbench --help`` is fast.
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from typing import Annotated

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
        self._old: dict[int, object] = {}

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
    config: Annotated[Path | None, typer.Argument(help="Experiment YAML; omitted: the built-in paper incremental GPC.")] = None,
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
        from gpcbench.rundir import check_run_name

        check_run_name(name or cfg.name)
        console = Console(stderr=True)
        n_steps = int(round(cfg.total_time / cfg.simulation.sample_time))
        with _StopFlag() as stop:
            if quiet:
                result = run_experiment(cfg, out, name=name, argv=sys.argv, should_stop=stop, report=report)
            else:
                from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

                columns = (TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                           TimeElapsedColumn(), TimeRemainingColumn())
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


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("gpcbench: interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":  # pragma: no cover
    main()
