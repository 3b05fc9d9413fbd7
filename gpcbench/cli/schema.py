"""``gpcbench schema``: the JSON Schema of the config (:func:`gpcbench.config.json_schema`)."""

from __future__ import annotations

import json

import typer


def schema() -> None:
    """Print the JSON Schema of the experiment config (for editors)."""
    from gpcbench.config import json_schema

    typer.echo(json.dumps(json_schema(), indent=2))
