"""The scripting API of ``import gpcbench``: names, configs, in-memory runs, run directories."""

from __future__ import annotations

import json
import subprocess
import sys
import typing
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import gpcbench
from gpcbench import build
from gpcbench.cli import app
from gpcbench.config import models

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "configs" / "paper"
SHORT = ["trajectory={type: point, duration: 0.6, hold: 0.6}", "simulation.steady_state_window=0.2",
         "simulation.settle_time=0.2"]
API = {"load_config", "replace", "default_config", "simulate_experiment", "run_experiment", "read_run",
       "GPCController", "PSDController", "ExperimentConfig", "RunResult", "SimulationResult", "GpcbenchError",
       "ConfigError", "DimensionError", "SimulationError", "RunLogError", "__version__"}
runner = CliRunner()


def _without_timing(metrics: dict) -> dict:
    return {key: value for key, value in metrics.items() if key != "timing"}


# --------------------------------------------------------------------------- names
def test_all_lists_the_api_and_dir_shows_it() -> None:
    assert set(gpcbench.__all__) == API
    assert sorted(gpcbench.__all__) == dir(gpcbench)
    for name in gpcbench.__all__:
        value = getattr(gpcbench, name)
        if name != "__version__":
            assert value.__doc__ and value.__doc__.strip(), name


def test_all_from_a_fresh_interpreter() -> None:
    code = "import gpcbench; print(sorted(gpcbench.__all__)); gpcbench.ExperimentConfig"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert eval(res.stdout) == sorted(API)


@pytest.mark.parametrize("module", ["gpcbench.build", "gpcbench.config", "gpcbench.config.validate",
                                    "gpcbench.experiment", "gpcbench.cli"])
def test_every_entry_module_imports_first(module: str) -> None:
    """No runtime import cycle: whichever module a user imports first, it loads."""
    subprocess.run([sys.executable, "-c", f"import {module}"], cwd=ROOT, check=True)


def test_cli_entry_points() -> None:
    from gpcbench.cli import main

    assert callable(main)
    res = subprocess.run([sys.executable, "-m", "gpcbench.cli", "--help"], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    for command in ("run", "validate", "schema", "plan", "report", "sweep"):
        assert f"  {command} " in res.stdout


def test_version_option_prints_the_package_version() -> None:
    res = subprocess.run([sys.executable, "-m", "gpcbench.cli", "--version"], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    assert res.stdout == f"gpcbench {gpcbench.__version__}\n"
    assert gpcbench.__version__.count(".") >= 1


def test_the_help_does_not_import_the_numerics() -> None:
    heavy = "('numpy', 'pydantic', 'gpcbench.config')"
    code = f"import sys, gpcbench.cli; print(sorted(m for m in {heavy} if m in sys.modules))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert res.stdout.strip() == "[]"


# --------------------------------------------------------------------------- configs
def test_load_config_from_a_dict_equals_the_file() -> None:
    from_file = gpcbench.load_config(PAPER / "incremental.yaml")
    import yaml

    data = yaml.safe_load((PAPER / "incremental.yaml").read_text())
    assert gpcbench.load_config(data) == from_file
    assert gpcbench.load_config(data, ["controller.prediction_horizon=20"]).controller.prediction_horizon == 20
    with pytest.raises(gpcbench.ConfigError, match=r"^<dict>: name: "):
        gpcbench.load_config({"name": "has space"})


def test_replace_returns_a_new_validated_config() -> None:
    cfg = gpcbench.load_config(PAPER / "incremental.yaml")
    new = gpcbench.replace(cfg, **{"controller.prediction_horizon": 20, "controller.control_horizon": 19})
    assert new.controller.prediction_horizon == 20 and new.controller.nu == 19
    assert cfg.controller.prediction_horizon == 10  # the original is untouched
    assert new.sha256() != cfg.sha256()
    line = gpcbench.replace(cfg, trajectory={"type": "line", "duration": 3.0})
    assert line.trajectory.type == "line" and line.total_time == pytest.approx(3.0 + 2.0)
    assert gpcbench.replace(cfg) == cfg


@pytest.mark.parametrize(("overrides", "match"), [
    ({"controller.prediction_horizon": 0}, r"replace: controller\.prediction_horizon: must be >= 1"),
    ({"controller.control_horizon": 11}, r"control_horizon \(11\) must not exceed prediction_horizon \(10\)"),
    ({"controller.horizon": 3}, r"controller\.horizon: unknown key"),
    ({"trajectory.end": [0.5, 0, 0]}, r"trajectory: pose outside the workspace"),
    ({"name.first": 1}, r"name is not a section"),
    ({"controller..N": 1}, r"malformed key"),
])
def test_replace_refuses_a_bad_value_at_once(overrides: dict, match: str) -> None:
    cfg = gpcbench.load_config(PAPER / "incremental.yaml", ["trajectory={type: line}"])
    with pytest.raises(gpcbench.ConfigError, match=match):
        gpcbench.replace(cfg, **overrides)


def test_total_time_is_computed_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    csv = tmp_path / "ref.csv"
    csv.write_text("t,x,z,psi\n0,0,0,0\n1.5,0.01,0,0\n")
    cfg = gpcbench.load_config({"trajectory": {"type": "file", "path": str(csv), "hold": 0.5}})

    def no_reading(path: str) -> float:
        raise AssertionError("total_time re-read the trajectory file")

    monkeypatch.setattr(models, "_file_duration", no_reading)
    assert cfg.total_time == cfg.total_time == pytest.approx(2.0)


def test_validating_a_planned_config_does_not_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_planning(*args: object) -> None:
        raise AssertionError("validation ran the planner")

    monkeypatch.setattr(build, "_plan_cached", no_planning)
    cfg = gpcbench.load_config(ROOT / "configs/examples/plan-and-track.yaml")
    assert cfg.trajectory.type == "planned"
    # the plan's start and end poses are still checked
    with pytest.raises(gpcbench.ConfigError, match=r"plan\.end: pose outside the workspace"):
        gpcbench.replace(cfg, **{"plan.end": [0.15, 0.0, 0.0]})


def test_every_config_type_has_a_builder() -> None:
    def types(union: object) -> set[str]:
        members = typing.get_args(typing.get_args(union)[0])
        return {m.model_fields["type"].default for m in members}

    assert types(models.TrajectoryConfig) == set(build.TRAJECTORY_BUILDERS)
    assert types(models.ControllerConfig) == set(build.CONTROLLER_BUILDERS)


# --------------------------------------------------------------------------- runs
def test_simulate_experiment_equals_the_cli_run(tmp_path: Path) -> None:
    """The acceptance check: the paper's incremental GPC in memory and through ``gpcbench run``."""
    sim = gpcbench.simulate_experiment(gpcbench.load_config(PAPER / "incremental.yaml"))
    res = runner.invoke(app, ["run", str(PAPER / "incremental.yaml"), "--out", str(tmp_path), "--no-report", "-q"])
    assert res.exit_code == 0, res.output
    on_disk = json.loads(next(tmp_path.iterdir()).joinpath("metrics.json").read_text())
    assert sim.status == on_disk["status"] == "completed"
    assert _without_timing(sim.metrics) == _without_timing(on_disk)
    assert sim.metrics["timing"].keys() == on_disk["timing"].keys()


@pytest.mark.parametrize("controller", ["absolute", "psd"])
def test_simulate_experiment_equals_the_cli_run_short(tmp_path: Path, controller: str) -> None:
    sim = gpcbench.simulate_experiment(gpcbench.load_config(PAPER / f"{controller}.yaml", SHORT))
    args = ["run", str(PAPER / f"{controller}.yaml"), "--out", str(tmp_path), "--no-report", "-q"]
    for item in SHORT:
        args += ["--set", item]
    assert runner.invoke(app, args).exit_code == 0
    on_disk = json.loads(next(tmp_path.iterdir()).joinpath("metrics.json").read_text())
    assert _without_timing(sim.metrics) == _without_timing(on_disk)


def test_simulation_arrays_are_one_row_per_sample() -> None:
    cfg = gpcbench.load_config(PAPER / "absolute.yaml", SHORT)
    records: list = []
    sim = gpcbench.simulate_experiment(cfg, callbacks=[records.append])
    n = len(records)
    assert n == len(sim) == sim.metrics["steps"] == round(cfg.total_time / cfg.simulation.sample_time)
    shapes = {"time": (n,), "outputs": (n, 3), "reference": (n, 3), "inputs": (n, 4), "states": (n, 6),
              "estimate": (n, 9)}
    assert {key: getattr(sim, key).shape for key in shapes} == shapes
    np.testing.assert_array_equal(sim.time, [r.t for r in records])
    np.testing.assert_array_equal(sim.outputs, [r.y for r in records])
    np.testing.assert_array_equal(sim.states, [np.r_[r.y, r.ydot] for r in records])
    np.testing.assert_array_equal(sim.reference, [r.ref for r in records])
    np.testing.assert_array_equal(sim.inputs, [r.applied for r in records])
    np.testing.assert_array_equal(sim.estimate, [r.x_hat for r in records])
    assert sim.status == "completed" and sim.stop_reason is None


def test_a_safety_stop_keeps_the_samples_so_far() -> None:
    cfg = gpcbench.load_config(PAPER / "psd.yaml", ["simulation.safety.max_tracking_error=1e-5",
                                                    "simulation.settle_time=0"])
    sim = gpcbench.simulate_experiment(cfg)
    assert sim.status == "safety_stop" and "position error" in sim.stop_reason
    assert 0 < len(sim) == sim.metrics["steps"] < 300
    assert sim.metrics["stop_reason"] == sim.stop_reason


def test_run_experiment_returns_the_simulation_and_writes_the_report(tmp_path: Path) -> None:
    cfg = gpcbench.load_config(PAPER / "incremental.yaml", SHORT)
    res = gpcbench.run_experiment(cfg, out=tmp_path)  # report=True by default, as the CLI
    assert isinstance(res, gpcbench.RunResult) and isinstance(res.simulation, gpcbench.SimulationResult)
    assert res.status == res.simulation.status == "completed"
    assert res.metrics == res.simulation.metrics == json.loads((res.run_dir / "metrics.json").read_text())
    assert any((res.run_dir / "figures").glob("*.png"))
    log = gpcbench.read_run(res.run_dir / "run.mcap")
    state, est = log.topics["/state"], log.topics["/estimate"]
    np.testing.assert_array_equal(np.c_[state["x"], state["z"], state["psi"]], res.simulation.outputs)
    np.testing.assert_array_equal(log.topics["/control/drive_force"]["applied"], res.simulation.inputs)
    np.testing.assert_array_equal(est["alpha"], res.simulation.estimate[:, 8])
    ref = log.topics["/reference"]
    np.testing.assert_array_equal(np.c_[ref["x"], ref["z"], ref["psi"]], res.simulation.reference)


def test_a_failed_build_gives_an_empty_simulation(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import gpcbench.experiment

    def broken(cfg: object) -> None:
        raise RuntimeError("broken build")

    monkeypatch.setattr(gpcbench.experiment, "build_experiment", broken)
    res = gpcbench.run_experiment(gpcbench.load_config(PAPER / "incremental.yaml", SHORT), out=tmp_path,
                                  report=False)
    assert res.status == "failed" and "broken build" in res.metrics["stop_reason"]
    assert len(res.simulation) == 0 and res.simulation.outputs.shape == (0, 3)


def test_gpc_controller_in_a_loop_of_ones_own() -> None:
    """The controller stepped by hand gives the library loop's commands (same estimates and preview)."""
    cfg = gpcbench.load_config(PAPER / "incremental.yaml", [*SHORT, "simulation.settle_time=0"])
    records: list = []
    gpcbench.simulate_experiment(cfg, callbacks=[records.append])
    exp = build.build_experiment(cfg)
    ctrl = exp.policy.controller
    assert isinstance(ctrl, gpcbench.GPCController)
    ctrl.reset()
    dt, n = cfg.simulation.sample_time, ctrl.N
    for rec in records[:20]:
        w_preview = exp.reference.evaluate(rec.t + dt * np.arange(1, n + 1))[0]
        u = ctrl.step(rec.x_hat, w_preview)
        np.testing.assert_allclose(u.actuator, rec.commanded, rtol=1e-9, atol=1e-9)
