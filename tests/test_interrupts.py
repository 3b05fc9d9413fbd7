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

# 1200 s simulated is 60 000 samples: at ~70x real time the run needs at least ~17 s of wall time,
# while the signal is sent a fraction of a second after run.mcap reaches 200 kB. The run cannot finish
# first, so the tests never race it.
LONG = ["--set", "simulation.duration=1200", "--no-report", "-q"]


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
    # The loop polls the stop flag every sample, so the process ends within about a second (measured
    # ~0.1 s); without the flag it would run its remaining ~17 s or more. The bound separates the two
    # even on a loaded machine.
    assert elapsed < 10.0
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


# Runs the real CLI in a subprocess, with one hook: the process sends itself SIGINT from inside the
# sweep's result callback, right after the first finished variant has been recorded. The signal thus
# always arrives while the sweep is still running; no timing decides it. GPCBENCH_TEST_EXECUTOR=serial
# runs the variants in the CLI's own process (the library's serial executor), so none can finish in a
# worker while the signal is handled.
_SWEEP_DRIVER = """
import os, signal, sys
import gpcbench.sweep as sweep
original = sweep.run_sweep
def run_sweep(*args, on_result=None, **kwargs):
    if os.environ.get("GPCBENCH_TEST_EXECUTOR"):
        kwargs["executor"] = os.environ["GPCBENCH_TEST_EXECUTOR"]
    def interrupt_after_first(row):
        if on_result is not None:
            on_result(row)
        os.kill(os.getpid(), signal.SIGINT)
    return original(*args, on_result=interrupt_after_first, **kwargs)
sweep.run_sweep = run_sweep
from gpcbench.cli import main
sys.argv = ["gpcbench", *sys.argv[1:]]
main()
"""


def _sweep_file(tmp_path: Path) -> Path:
    sweep = tmp_path / "sweep.yaml"
    paper = Path(__file__).resolve().parents[1] / "configs" / "paper" / "absolute.yaml"
    sweep.write_text(
        f"base: {paper}\n"
        "set: {simulation.duration: 3.0, simulation.steady_state_window: 0.5}\n"
        "grid: {controller.prediction_horizon: [10, 11, 12, 13, 14, 15, 16, 17]}\n"
    )
    return sweep


@pytest.mark.parametrize("executor", ["serial", "local"])
def test_sigint_during_a_sweep_keeps_completed_variants_and_resume_finishes(tmp_path: Path, executor: str) -> None:
    sweep = _sweep_file(tmp_path)
    out = tmp_path / "out"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    args = ["sweep", str(sweep), "--out", str(out), "--workers", "1", "-q"]
    proc = subprocess.run([sys.executable, "-c", _SWEEP_DRIVER, *args], capture_output=True, text=True,
                          env=dict(env, GPCBENCH_TEST_EXECUTOR=executor), timeout=300)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr, proc.stderr
    assert not (out / ".sweep.lock").exists()
    done = sorted(p.parent.name for p in out.glob("runs/0*/metrics.json"))
    if executor == "serial":
        # In-process: the signal arrives before the second variant starts.
        assert len(done) == 1
    else:
        # The worker may finish the variant it was running while the signal is handled; the rest stop.
        assert 1 <= len(done) <= 8
    before = {name: (out / "runs" / name / "metrics.json").stat().st_mtime_ns for name in done}
    cmd = [sys.executable, "-m", "gpcbench.cli", *args, "--resume"]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    rows = summary["rows"] if isinstance(summary, dict) else summary
    assert len(rows) == 8 and all(r["status"] == "completed" for r in rows)
    # the variants finished before the signal were not run again
    assert {name: (out / "runs" / name / "metrics.json").stat().st_mtime_ns for name in done} == before
