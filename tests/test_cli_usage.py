"""Usage errors of every command: one line naming the option or argument and what was expected, exit 2."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from gpcbench.cli import app


@pytest.mark.parametrize(("argv", "expected"), [
    (["run", "--bogus"], ["gpcbench run:", "--bogus"]),
    (["report", "-z"], ["gpcbench report:", "-z"]),
    (["report"], ["gpcbench report:", "missing argument RUN_DIR"]),
    (["sweep", "run"], ["gpcbench sweep run:", "missing argument SWEEP_FILE"]),
    (["run", "--speed", "abc"], ["gpcbench run:", "'--speed'", "valid number"]),
    (["run", "--speed", "-1"], ["'--speed'", "greater than or equal to 0"]),
    (["run", "--out"], ["'--out'", "requires an argument"]),
    (["rn"], ["no such command 'rn'", "Did you mean 'run'?"]),
    (["analyze", "--pose"], ["--pose"]),
])
def test_a_usage_error_is_one_line_naming_what_was_wrong(argv, expected) -> None:
    result = CliRunner().invoke(app, argv)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("gpcbench: error: ")
    for part in expected:
        assert part in lines[0], (part, lines[0])
    assert "Usage:" not in result.stderr and "Traceback" not in result.output
    assert result.stdout == ""


def test_help_and_version_are_unchanged() -> None:
    runner = CliRunner()
    top = runner.invoke(app, ["--help"])
    assert top.exit_code == 0 and top.stdout.startswith("Usage: gpcbench [OPTIONS] COMMAND")
    sub = runner.invoke(app, ["report", "--help"])
    assert sub.exit_code == 0 and "RUN_DIR" in sub.stdout and "--format" in sub.stdout
    version = runner.invoke(app, ["--version"])
    assert version.exit_code == 0 and version.stdout.startswith("gpcbench ")
    bare = runner.invoke(app, ["sweep"])  # a bare group shows its help
    assert "Usage: gpcbench sweep" in bare.output
