"""``gpcbench analyze``: stability margins of the configured loop at a pose (no simulation)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from gpcbench.cli.options import SetOption, load_experiment


def analyze(
    config: Annotated[
        Path | None, typer.Argument(help="Experiment YAML; omitted: the built-in paper incremental GPC.")
    ] = None,
    set_: SetOption = None,
    pose: Annotated[
        str | None, typer.Option("--pose", help="Operating pose x,z,psi [m, m, rad]; default the reference's end pose.")
    ] = None,
    figure: Annotated[
        Path | None, typer.Option("--figure", help="Also draw the Bode/Nyquist figure of the broken loop "
                                  "(.png, .svg or .pdf).")
    ] = None,
) -> None:
    """Print the stability margins of the loop linearized at a pose; simulate nothing."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from gpcbench.analysis import analyze_loop, describe
    from gpcbench.errors import ConfigError

    at = None
    if pose is not None:
        try:
            at = [float(v) for v in pose.split(",")]
        except ValueError:
            raise ConfigError(f"--pose {pose!r}: expected three numbers x,z,psi [m, m, rad]") from None
        if len(at) != 3:
            raise ConfigError(f"--pose {pose!r}: expected three numbers x,z,psi [m, m, rad], got {len(at)}")
    if figure is not None:
        from gpcbench.report import FORMATS

        if figure.suffix.lower().lstrip(".") not in FORMATS:  # before the analysis, not after it
            raise ConfigError(f"--figure {figure}: expected a file ending in {', '.join('.' + f for f in FORMATS)}")
    cfg = load_experiment(config, set_)
    result = analyze_loop(cfg, at)
    state = "stable" if result.margins.stable else "UNSTABLE"
    table = Table(title=f"{cfg.name}: linearized loop at rest, {state}", header_style="bold")
    table.add_column("margin")
    table.add_column("value", justify="right")
    for label, value in describe(result):
        table.add_row(escape(label), escape(f"{value:.4g}" if isinstance(value, float) else str(value)))
    Console().print(table)
    if figure is not None:
        from gpcbench.report import write_stability_figure  # matplotlib: only when drawing

        typer.echo(f"figure: {write_stability_figure(result.record(), cfg.name, figure)}")
    if not result.margins.stable:
        raise typer.Exit(1)
