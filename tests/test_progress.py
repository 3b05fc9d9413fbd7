"""Progress on every step over a second: run (samples, then figures), report (figures), plan (stages)."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

import gpcbench
from gpcbench.cli import app
from gpcbench.plan.run import run_plan
from gpcbench.report import write_report

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "data" / "golden-run"


def test_write_report_names_each_figure_before_drawing_it(tmp_path) -> None:
    calls: list[tuple[str, int, int]] = []
    report = write_report([GOLDEN], out=tmp_path, progress=lambda *a: calls.append(a))
    assert calls == [("overview", 0, 2), ("controller", 1, 2), ("report.md", 2, 2)]
    assert set(report.figures) == {"overview", "controller"}


def test_run_plan_reports_its_stages(tmp_path) -> None:
    calls: list[tuple[str, int, int]] = []
    cfg = gpcbench.default_config(["name=default", "plan={}"])  # the built-in plan, as `gpcbench plan`
    run_plan(cfg, tmp_path, on_stage=lambda *a: calls.append(a))
    assert [c[0] for c in calls] == ["planning", "writing trajectory.csv, plan.mcap", "drawing figures", "done"]
    assert [c[1] for c in calls] == [0, 1, 2, 3] and {c[2] for c in calls} == {3}


def test_the_cli_shows_figure_progress_on_a_terminal_only(tmp_path) -> None:
    runner = CliRunner()
    # FORCE_COLOR makes Rich treat the captured stderr as a terminal
    shown = runner.invoke(app, ["report", str(GOLDEN), "--out", str(tmp_path / "a")], env={"FORCE_COLOR": "1"})
    assert shown.exit_code == 0, shown.output
    assert "report: overview" in shown.stderr and "report: controller" in shown.stderr
    quiet = runner.invoke(app, ["report", str(GOLDEN), "--out", str(tmp_path / "c"), "-q"], env={"FORCE_COLOR": "1"})
    assert quiet.exit_code == 0 and quiet.stderr == "", quiet.stderr


def test_no_bar_on_a_pipe(monkeypatch) -> None:
    from gpcbench.cli.progress import bar

    monkeypatch.delenv("FORCE_COLOR", raising=False)
    monkeypatch.delenv("TTY_COMPATIBLE", raising=False)
    with bar("x", 3, quiet=False) as shown:  # pytest's captured stderr is not a terminal
        assert shown is None
    monkeypatch.setenv("FORCE_COLOR", "1")
    with bar("x", 3, quiet=False) as shown:
        assert shown is not None
        shown.stage("drawing", 1, 3)
