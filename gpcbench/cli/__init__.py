"""The ``gpcbench`` command line (Typer)."""

from gpcbench.cli.app import app, main

__all__ = ["app", "main"]
