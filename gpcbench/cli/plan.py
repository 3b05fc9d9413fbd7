"""``gpcbench plan``: plan a trajectory (:func:`gpcbench.plan.run.run_plan`)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from gpcbench.cli.options import SetOption, load_experiment
from gpcbench.cli.progress import bar


def plan(
    config: Annotated[Path | None, typer.Argument(
        help="Config with a plan section; omitted: the built-in robot and the default plan.")] = None,
    out: Annotated[Path, typer.Option("--out", help="Parent folder of the plan directory.")] = Path("runs"),
    set_: SetOption = None,
    name: Annotated[str | None, typer.Option("--name", help="Name (default: the config's name).")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Plan a quadratically-optimal trajectory (paper §3.3) and write trajectory.csv, plan.mcap, figures."""
    from gpcbench.errors import ConfigError
    from gpcbench.plan.run import PLAN_EXAMPLE, run_plan

    if config is None:
        cfg = load_experiment(None, ["name=default", "plan={}", *(set_ or [])])
    else:
        cfg = load_experiment(config, set_)
    if cfg.plan is None:
        raise ConfigError(f"{config}: no plan section (add e.g. {PLAN_EXAMPLE})")
    with bar(cfg.name, 3, quiet) as shown:
        result = run_plan(cfg, out, name=name, argv=sys.argv, on_stage=shown.stage if shown else None)
    s = result.summary
    typer.echo(f"plan directory: {result.plan_dir}")
    typer.echo(f"terminal miss {s['terminal']['position_miss_mm']:.3g} mm, "
               f"{s['terminal']['rotation_miss_mrad']:.3g} mrad; max drive force "
               f"{s['effort']['drive_force_max_N']:.1f} N (limit {s['effort']['drive_force_limit_N']:g} N); "
               f"N {s['horizons']['schedule']}")
    for warning in ([] if s["effort"]["within_limit"] else ["planned drive forces exceed the limit"]) + (
            [] if s["path"]["inside_workspace"] else ["the planned path leaves the workspace"]):
        typer.echo(f"gpcbench: warning: {warning}", err=True)
