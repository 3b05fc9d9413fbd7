"""The ``gpcbench`` command line: the Typer app, its error handling and ``main``.

Each command is one module of :mod:`gpcbench.cli` (``run``, ``validate``, ``schema``, ``plan``,
``report``, ``sweep``), a thin function over one library function. Exit codes, for every command:

- 0: done;
- 1: the run failed or was stopped (safety stop, SIGINT/SIGTERM: ``gpcbench: interrupted``), the
  figures could not be drawn, or the machine failed (disk full, read-only file system, out of
  memory: one line naming the file);
- 2: bad input (config, sweep file, option, run directory), nothing written; a usage error (unknown
  option or command, missing argument, bad option value) is one line too, naming the option.

A library error is one line on stderr (``--debug`` shows the traceback); this is handled once,
here, for every command, and file-derived text in it is shown with its control characters escaped.
The commands import the library inside their function so that ``gpcbench --help`` stays fast.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Sequence
from types import FrameType
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

from gpcbench._text import printable
from gpcbench.cli import analyze, plan, replay, report, run, schema, sweep, validate
from gpcbench.errors import ConfigError, GpcbenchError, RunLogError

_state = {"debug": False}
#: Typer vendors click: its usage errors derive from these (found through the public BadParameter).
_CLICK_EXCEPTION: type[Exception] = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")
_USAGE_ERROR: type[Exception] = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")


class _App(TyperGroup):
    """The top-level group: maps a :class:`~gpcbench.errors.GpcbenchError` to one line and an exit code."""

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None,
             complete_var: str | None = None, standalone_mode: bool = True, windows_expand_args: bool = True,
             **extra: Any) -> Any:
        """Run the command line; a usage error (unknown option or command, missing argument, bad value) is one line.

        click would print a usage block, a hint and the error over four lines for every subcommand;
        here, for all of them at once, it is ``gpcbench: error: <command>: <what was wrong>
        (see '<command> --help')`` on stderr, exit code 2. ``--help`` is untouched.
        """
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False,
                              windows_expand_args=windows_expand_args, **extra)
        except _CLICK_EXCEPTION as exc:
            if not standalone_mode:
                raise
            if type(exc).__name__ == "NoArgsIsHelpError":  # a bare group: its help, as before
                typer.echo(_message(exc), err=True)
                sys.exit(int(getattr(exc, "exit_code", 2)))
            ctx = getattr(exc, "ctx", None)
            where = f"{ctx.command_path}: " if ctx is not None else ""
            hint = f" (see '{ctx.command_path} --help')" if isinstance(exc, _USAGE_ERROR) and ctx else ""
            text = " ".join(line.strip() for line in _message(exc).splitlines() if line.strip())
            typer.echo(f"gpcbench: error: {where}{text[:1].lower() + text[1:]}".rstrip(".") + hint, err=True)
            sys.exit(int(getattr(exc, "exit_code", 2)))
        except typer.Abort:
            if not standalone_mode:
                raise
            typer.echo("gpcbench: interrupted", err=True)
            sys.exit(1)
        if not standalone_mode:
            return rv
        sys.exit(rv if isinstance(rv, int) else 0)

    def invoke(self, ctx: Any) -> Any:  # Any: click.Context, or typer's vendored copy of it
        try:
            return super().invoke(ctx)
        except GpcbenchError as exc:
            if _state["debug"]:
                raise
            code = 2 if isinstance(exc, ConfigError | RunLogError) else 1
            _fail(str(exc), code)
        except KeyboardInterrupt:
            _fail("interrupted", 1, prefix="gpcbench: ")
        except OSError as exc:  # disk full, quota, read-only file system, I/O error
            if _state["debug"]:
                raise
            where = f"{exc.filename}: " if exc.filename else ""
            _fail(f"{where}{exc.strerror or exc}", 1)
        except MemoryError:
            if _state["debug"]:
                raise
            _fail("out of memory", 1)


def _message(exc: Any) -> str:
    """Return the text of a click exception, a missing argument named as ``--help`` shows it (RUN_DIR, CONFIG)."""
    param = getattr(exc, "param", None)
    if type(exc).__name__ == "MissingParameter" and param is not None:
        if getattr(param, "param_type_name", "") == "argument":
            return f"missing argument {(getattr(param, 'metavar', None) or param.name or '?').upper()}"
        return f"missing option {'/'.join(getattr(param, 'opts', None) or [param.name or '?'])}"
    return str(exc.format_message())


def _fail(message: str, code: int, prefix: str = "gpcbench: error: ") -> None:
    typer.echo(prefix + printable(message), err=True)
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


def _print_version(value: bool) -> None:
    if value:
        from gpcbench import __version__

        typer.echo(f"gpcbench {__version__}")
        raise typer.Exit(0)


@app.callback()
def _main(
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks on errors.")] = False,
    version: Annotated[bool, typer.Option(
        "--version", callback=_print_version, is_eager=True, help="Print the version and exit.")] = False,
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


def _terminate(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def main() -> None:
    """Console-script entry point: SIGTERM ends a command as SIGINT does (exit 1, cleaned up)."""
    signal.signal(signal.SIGTERM, _terminate)
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("gpcbench: interrupted", err=True)
        sys.exit(1)


if __name__ == "__main__":  # pragma: no cover
    main()
