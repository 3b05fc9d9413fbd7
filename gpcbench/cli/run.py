"""``gpcbench run``: one closed-loop experiment (:func:`gpcbench.run_experiment`)."""

from __future__ import annotations

import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer

from gpcbench.cli.options import SetOption, StopFlag, load_experiment
from gpcbench.cli.progress import bar
from gpcbench.cli.replay import HostOption, PortOption, WaitOption
from gpcbench.storage import Store, is_remote


class LogTime(StrEnum):
    """``--log-time``: where run.mcap's log times start."""

    wall = "wall"
    sim = "sim"


def run(
    config: Annotated[
        Path | None, typer.Argument(help="Experiment YAML; omitted: the built-in paper incremental GPC.")
    ] = None,
    out: Annotated[str, typer.Option(
        "--out", help="Parent folder of the run directory: a path or a URL such as s3://bucket/prefix.")] = "runs",
    set_: SetOption = None,
    name: Annotated[str | None, typer.Option("--name", help="Run name (default: the config's name).")] = None,
    report: Annotated[bool, typer.Option("--report/--no-report", help="Draw the figures at the end.")] = True,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar or table.")] = False,
    live: Annotated[bool, typer.Option("--live", help="Stream every topic to Foxglove while the run goes.")] = False,
    host: HostOption = "127.0.0.1",
    port: PortOption = 8765,
    speed: Annotated[
        float, typer.Option("--speed", min=0.0, help="With --live: simulated s per wall-clock s (0: fastest).")
    ] = 1.0,
    wait_for_client: WaitOption = False,
    strict: Annotated[
        bool, typer.Option("--strict", help="Exit 1 if the run has any warning (metrics.json 'warnings').")
    ] = False,
    analyze: Annotated[
        bool, typer.Option("--analyze/--no-analyze", help="Also compute the loop's stability margins (GPC; ~1 s).")
    ] = False,
    log_time: Annotated[
        LogTime, typer.Option("--log-time", help="run.mcap log times: wall-clock from the start, or sim time from 0.")
    ] = LogTime.wall,
) -> None:
    """Run one closed-loop experiment and write its run directory."""
    from gpcbench._text import printable
    from gpcbench.experiment import run_experiment
    from gpcbench.log.rundir import check_run_name

    cfg = load_experiment(config, set_)
    check_run_name(name or cfg.name)
    n_steps = int(round(cfg.total_time / cfg.simulation.sample_time))
    store = Store(out) if is_remote(out) else None
    if store is not None:
        store.check()  # a missing bucket or refused credentials: one line before the run
    with StopFlag() as stop, _live(live, host, port) as server, _local_out(out, store) as where:
        if server is not None and wait_for_client and not server.wait_for_client(stop):
            raise typer.Exit(1)
        with bar(cfg.name, n_steps, quiet) as bar_:
            result = run_experiment(cfg, where, name=name, argv=sys.argv,
                                    progress=bar_.samples(n_steps) if bar_ else None, should_stop=stop,
                                    report=report, sink=server.publish if server is not None else None,
                                    pace=speed if server is not None else 0.0, analyze=analyze,
                                    report_progress=bar_.stage if bar_ else None,
                                    log_time=log_time.value)
        if store is not None:  # the whole run directory, then its marker (gpcbench.storage)
            shown = f"{store.url}/{store.publish_new(result.run_dir.name, result.run_dir)}"
            drawn = (result.run_dir / "figures" / "report.md").is_file()
        if server is not None and not stop():
            typer.echo("live: run finished; serving until the viewer disconnects (Ctrl-C ends)", err=True)
            server.wait_for_clients_to_leave(stop)
    m = result.metrics
    late_signal = stop.requested and result.status == "completed"
    if not quiet:
        from rich.console import Console

        Console().print(_metrics_table(m, f"{m['controller']}: {result.status}"))
    typer.echo(printable(f"run directory: {result.run_dir if store is None else shown}"))
    typer.echo(printable(f"status: {result.status}" + (f" ({m['stop_reason']})" if m.get("stop_reason") else "")))
    if store is not None:
        typer.echo(printable(f"report: {shown}/figures/report.md" if drawn else f"report: gpcbench report {shown}"))
    figures = result.run_dir / "figures"
    if store is None and report and not result.report_error and (figures / "report.md").is_file():
        pngs = ", ".join(p.name for p in sorted(figures.glob("*.png"))[:3])
        typer.echo(printable(f"report: {figures / 'report.md'}" + (f" ({pngs})" if pngs else "")))
    if store is None and (result.run_dir / "run.mcap").is_file():
        typer.echo(printable(f"foxglove: gpcbench replay {result.run_dir}  (or open its run.mcap in Foxglove)"))
    warnings = [str(w) for w in m.get("warnings") or []]
    for warning in warnings:  # one line each: saturation, oscillation, estimate, stability
        typer.echo(printable(f"gpcbench: warning: {warning}"), err=True)
    if result.report_error:
        typer.echo(printable(f"gpcbench: error: the figures could not be drawn: {result.report_error}"), err=True)
    if late_signal:  # the signal came as the finished run directory was renamed into place
        typer.echo("gpcbench: interrupted (after the run directory was complete)", err=True)
    if result.status != "completed" or result.report_error or late_signal:
        raise typer.Exit(1)
    if strict and warnings:
        typer.echo(f"gpcbench: --strict: {len(warnings)} warning(s)", err=True)
        raise typer.Exit(1)


@contextmanager
def _local_out(out: str, store: Store | None) -> Iterator[str]:
    """Yield the folder the run is written into: ``out`` itself, or a local temporary one for a URL."""
    if store is None:
        yield out
        return
    with tempfile.TemporaryDirectory(prefix="gpcbench-run-") as tmp:
        yield tmp


@contextmanager
def _live(live: bool, host: str, port: int) -> Iterator[Any]:
    """Start the Foxglove server of ``--live`` (yield None without it) and print where to connect."""
    if not live:
        yield None
        return
    from gpcbench.log.live import LiveServer

    with LiveServer(host, port) as server:
        typer.echo(f"live: {server.url}", err=True)
        typer.echo(server.hint, err=True)
        yield server


def _metrics_table(metrics: dict[str, Any], title: str) -> Any:
    from rich.table import Table

    table = Table(title=title, show_header=True, header_style="bold")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for group in ("tracking", "effort", "timing"):
        for key, value in metrics.get(group, {}).items():
            shown = "-" if value is None else (f"{value:.4g}" if isinstance(value, float) else str(value))
            table.add_row(f"{group}.{key}", shown)
    return table
