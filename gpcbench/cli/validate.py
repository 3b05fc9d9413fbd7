"""``gpcbench validate``: check configs (:func:`gpcbench.load_config`), run nothing."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from gpcbench.cli.options import SetOption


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
