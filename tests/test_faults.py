"""Numerical faults end as `safety_stop` with a reason, never a traceback."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from gpcbench.build import build_experiment
from gpcbench.cli import app
from gpcbench.config import load_config
from gpcbench.safety import SafetyLimits, SafetyMonitor
from gpcbench.simulate import simulate
from gpcbench.tools.check_mcap import check_mcap

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper"
runner = CliRunner()


def _run(tmp_path: Path, config: str, *overrides: str):
    args = ["run", str(PAPER / config), "--out", str(tmp_path), "--no-report", "-q"]
    for item in overrides:
        args += ["--set", item]
    res = runner.invoke(app, args)
    assert "Traceback" not in res.output
    run_dir = next(tmp_path.iterdir())
    return res, json.loads((run_dir / "metrics.json").read_text()), run_dir


def test_diverging_controller_is_stopped(tmp_path: Path) -> None:
    # lambda_u = 1e-8 s/N is far too small for the 10 % gravity mismatch: the loop diverges.
    res, metrics, run_dir = _run(tmp_path, "incremental.yaml", "controller.input_weight=1e-8")
    assert res.exit_code == 1
    assert metrics["status"] == "safety_stop"
    assert "workspace limit" in metrics["stop_reason"] or "diverging" in metrics["stop_reason"]
    assert check_mcap(run_dir / "run.mcap") == []


def test_singular_pose_is_stopped(tmp_path: Path) -> None:
    # cond(J) is 2.020 at the home pose and grows away from it (2.047 at x = 0.1 m). With the limit
    # at 2.025 a diverging loop that holds the home pose reaches the "singular" region first.
    res, metrics, _ = _run(tmp_path, "incremental.yaml", "trajectory={type: point, target: [0, 0, 0], duration: 0.5}",
                           "simulation.safety.max_condition_number=2.025", "controller.input_weight=1e-8")
    assert res.exit_code == 1
    assert metrics["status"] == "safety_stop"
    assert metrics["stop_reason"].startswith("singular pose: cond(J)")


def test_nan_from_a_bad_parameter_is_stopped() -> None:
    # A NaN parameter handed to the library directly (configs refuse NaN): the controller's
    # gravity scale. The safety logic sees a non-finite command and stops before the plant moves.
    cfg = load_config(PAPER / "absolute.yaml")
    exp = build_experiment(cfg)
    exp.policy.controller.model.gravity_scale = float("nan")
    with np.errstate(all="ignore"):
        res = simulate(exp.plant, exp.robot, exp.observer, exp.policy, exp.reference, exp.safety,
                       exp.n_steps, exp.dt)
    assert res.status == "safety_stop"
    assert "non-finite drive-force command" in res.stop_reason
    assert np.all(np.isfinite(exp.plant.y))


def test_safety_monitor_reasons() -> None:
    mon = SafetyMonitor(SafetyLimits(max_condition_number=10.0, max_saturated_steps=2))
    y, q = np.zeros(3), np.zeros(4)
    assert mon.check_state(y, q, 2.0, 0.0) is None
    assert "singular pose" in mon.check_state(y, q, 11.0, 0.0)
    assert "non-finite" in mon.check_state(np.array([np.nan, 0, 0]), q, 2.0, 0.0)
    assert "stroke" in mon.check_state(y, np.array([0, 0.3, 0, 0]), 2.0, 0.0)
    assert "diverging" in mon.check_state(y, q, 2.0, 0.06)
    applied, sat, reason = mon.limit_command(np.array([200.0, -200.0, 10.0, 0.0]))
    assert np.allclose(applied, [160, -160, 10, 0]) and sat.tolist() == [True, True, False, False]
    assert reason is None
    _, _, reason = mon.limit_command(np.array([200.0, 0, 0, 0]))
    assert "saturated for 2 consecutive samples" in reason
    assert mon.saturated_steps == 2
