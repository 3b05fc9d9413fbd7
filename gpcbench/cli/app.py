"""The ``gpcbench`` command line: the Typer app, its error handling and ``main``.

Each command is one module of :mod:`gpcbench.cli` (``run``, ``validate``, ``schema``, ``plan``,
``report``, ``sweep``), a thin function over one library function. Exit codes: 0 done, 1 the run
failed or was stopped (safety, signal), 2 bad input. A library error is one line on stderr
(``--debug`` shows the traceback); this is handled once, here, for every command. The commands
import the library inside their function so that ``gpcbench --help`` stays fast.
"""

from __future__ import annotations

import sys
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

from gpcbench.cli import analyze, plan, replay, report, run, schema, sweep, validate
from gpcbench.errors import ConfigError, GpcbenchError, RunLogError

_state = {"debug": False}


class _App(TyperGroup):
    """The top-level group: maps a :class:`~gpcbench.errors.GpcbenchError` to one line and an exit code."""

    def invoke(self, ctx: Any) -> Any:  # Any: click.Context, or typer's vendored copy of it
        try:
            return super().invoke(ctx)
        except GpcbenchError as exc:
            if _state["debug"]:
                raise
            code = 2 if isinstance(exc, ConfigError | RunLogError) else 1
            typer.echo(f"gpcbench: error: {exc}", err=True)
            raise typer.Exit(code) from None


app = typer.Typer(
    cls=_App,
    name="gpcbench",
    help="Predictive control experiments for redundantly actuated parallel robots.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


@app.callback()
def _main(
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks on errors.")] = False,
) -> None:
    """Predictive control experiments for redundantly actuated parallel robots."""
    _state["debug"] = debug


app.command()(run.run)
app.command()(validate.validate)
app.command()(schema.schema)
app.add_typer(sweep.sweep_app, name="sweep")
app.command()(plan.plan)
app.command()(report.report)
app.command()(analyze.analyze)
app.command()(replay.replay)


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("gpcbench: interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":  # pragma: no cover
    main()
