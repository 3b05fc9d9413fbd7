"""Signals and kills during `gpcbench run`: finished logs, honest status, nothing half-complete."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gpcbench.log import read_run
from gpcbench.tools.check_mcap import check_mcap

LONG = ["--set", "simulation.duration=300", "--no-report", "-q"]


def _start(out: Path) -> subprocess.Popen:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    return subprocess.Popen([sys.executable, "-m", "gpcbench.cli", "run", "--out", str(out), *LONG],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _wait_for_mcap(out: Path, proc: subprocess.Popen, min_bytes: int = 200_000, timeout: float = 60.0) -> None:
    """Wait until the run is well under way (its run.mcap has grown)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        files = list(out.glob(".incomplete-*/run.mcap"))
        if files and files[0].stat().st_size >= min_bytes:
            return
        time.sleep(0.05)
    proc.kill()
    pytest.fail("the run did not start writing run.mcap in time")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_finishes_the_run_cleanly(tmp_path: Path, sig: signal.Signals) -> None:
    proc = _start(tmp_path)
    _wait_for_mcap(tmp_path, proc)
    sent = time.monotonic()
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=30)
    elapsed = time.monotonic() - sent
    # The loop polls the stop flag every sample, so the process ends within about a second; the
    # generous bound keeps a loaded CI machine from failing the test (the measured value is ~0.1 s).
    assert elapsed < 5.0
    assert proc.returncode == 1, stderr
    assert "Traceback" not in stderr
    runs = [p for p in tmp_path.iterdir() if not p.name.startswith(".")]
    assert len(runs) == 1 and not list(tmp_path.glob(".incomplete-*"))
    run_dir = runs[0]
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["status"] == "interrupted"
    assert 0 < metrics["steps"] < 15000
    assert json.loads((run_dir / "meta.json").read_text())["status"] == "interrupted"
    assert check_mcap(run_dir / "run.mcap") == []
    data = read_run(run_dir / "run.mcap", topics=["/state"])
    assert len(data.topics["/state"]["t"]) == metrics["steps"]


def test_kill_9_leaves_nothing_that_looks_complete(tmp_path: Path) -> None:
    proc = _start(tmp_path)
    _wait_for_mcap(tmp_path, proc)
    proc.kill()
    proc.communicate(timeout=30)
    assert [p for p in tmp_path.iterdir() if not p.name.startswith(".incomplete-")] == []


def test_sigint_during_a_sweep_keeps_completed_variants_and_resume_finishes(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep.yaml"
    paper = Path(__file__).resolve().parents[1] / "configs" / "paper" / "absolute.yaml"
    sweep.write_text(
        f"base: {paper}\n"
        "set: {simulation.duration: 3.0, simulation.steady_state_window: 0.5}\n"
        "grid: {controller.prediction_horizon: [10, 11, 12, 13, 14, 15, 16, 17]}\n"
    )
    out = tmp_path / "out"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    cmd = [sys.executable, "-m", "gpcbench.cli", "sweep", str(sweep), "--out", str(out), "--workers", "1", "-q"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(out.glob("runs/0*/metrics.json")):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode != 0 and "Traceback" not in stderr
    done = sorted(p.parent.name for p in out.glob("runs/0*/metrics.json"))
    assert 1 <= len(done) < 8
    before = {name: (out / "runs" / name / "metrics.json").stat().st_mtime_ns for name in done}
    res = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    rows = summary["rows"] if isinstance(summary, dict) else summary
    assert len(rows) == 8 and all(r["status"] == "completed" for r in rows)
    # the variants finished before the signal were not run again
    assert {name: (out / "runs" / name / "metrics.json").stat().st_mtime_ns for name in done} == before
