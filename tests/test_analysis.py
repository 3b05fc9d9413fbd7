"""``gpcbench analyze``: the linearized loop describes the code that runs, and its margins predict the simulation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq
from typer.testing import CliRunner

import gpcbench
from gpcbench.analysis import analyze_loop, hold_at_rest
from gpcbench.build import build_experiment
from gpcbench.cli import app

PAPER = "configs/paper/{}.yaml"


@pytest.fixture(scope="module")
def incremental() -> gpcbench.ExperimentConfig:
    return gpcbench.load_config(PAPER.format("incremental"))


def test_the_plant_model_predicts_one_sample_of_the_nonlinear_plant(incremental) -> None:
    a = analyze_loop(incremental)
    _, B, C, _ = a.plant
    plant = build_experiment(incremental).plant
    dF = np.array([1.0, -0.5, 0.3, 0.2])  # N, a small step away from the holding force
    plant.reset(a.pose)
    plant.step(a.holding_force + dF)
    # RK4 with 10 sub-steps against the exact ZOH of the linearization (deviations from rest): the
    # difference is the quadratic remainder (~dF^2) and the RK4 error, far below the response.
    predicted = C @ B @ dF
    response = plant.y - a.pose
    assert np.abs(response).max() > 1e-5  # m, rad: the step moves the platform
    assert np.abs(response - predicted).max() < 1e-4 * np.abs(response).max()


def test_the_controller_model_reproduces_observer_and_gpc_over_many_samples(incremental) -> None:
    a = analyze_loop(incremental)
    Ak, Bk, Ck, Dk = a.controller
    exp = build_experiment(incremental)
    obs, gpc = exp.observer, exp.policy.controller
    w = np.tile(a.pose, (gpc.N, 1))
    # Start both at rest; the real objects at the holding input, then feed the same small
    # measurement disturbance to both.
    hold_at_rest(obs, gpc, a.pose, a.holding_force)
    rng = np.random.default_rng(0)
    x = np.zeros(Ak.shape[0])
    worst = scale = 0.0
    for _ in range(40):
        dy = 1e-6 * rng.standard_normal(3)  # m: a few encoder counts
        actuator = gpc.step(obs.step(a.pose + dy), w).actuator
        obs.update(actuator)
        command = actuator - a.holding_force
        linear = Ck @ x + Dk @ dy
        x = Ak @ x + Bk @ dy
        worst = max(worst, float(np.abs(command - linear).max()))
        scale = max(scale, float(np.abs(command).max()))
    assert scale > 1e-3  # the disturbance moves the command (N)
    assert worst < 1e-5 * scale


def test_margins_of_the_paper_loops_are_consistent(incremental) -> None:
    inc = analyze_loop(incremental)
    ab = analyze_loop(gpcbench.load_config(PAPER.format("absolute")))
    for a in (inc, ab):
        m = a.margins
        assert m.stable and 0 < m.disk_margin < 2
        assert m.gain_margin_dB > 0 and m.phase_margin_deg > 0 and m.delay_margin_s > 0
        assert len(m.inputs) == 4
    assert set(inc.metrics()) == {"spectral_radius", "gain_margin_dB", "phase_margin_deg", "disk_margin",
                                  "delay_margin_ms"}
    # The incremental integrator's internal-force direction is hidden: a pole at exactly 1.
    assert np.isclose(np.abs(inc.hidden_poles), 1.0, atol=1e-9).sum() == 1


@pytest.mark.slow
def test_the_critical_current_lag_predicts_the_simulation() -> None:
    # The analysis finds the current lag at which the absolute loop loses stability; the nonlinear
    # simulation (encoders, saturation, the S and a 34 s hold) stays quiet at 0.8x that lag and
    # oscillates into saturation at 1.3x.
    cfg = gpcbench.load_config(PAPER.format("absolute"))

    def radius(lag: float) -> float:
        return analyze_loop(gpcbench.replace(cfg, **{"plant.current_lag": lag})).margins.spectral_radius - 1.0

    critical = brentq(radius, 1e-5, 2e-2, xtol=2e-6)
    quiet, loud = (gpcbench.simulate_experiment(gpcbench.replace(
        cfg, **{"plant.current_lag": f * critical, "simulation.duration": 40.0})) for f in (0.8, 1.3))
    tail = slice(-250, None)  # the last 5 s of the hold

    def ptp_mm(sim) -> float:
        return 1e3 * float(np.ptp(np.hypot(*(sim.reference - sim.outputs)[tail, :2].T)))

    assert quiet.metrics["effort"]["saturated_steps"] == 0 and ptp_mm(quiet) < 0.02
    assert loud.metrics["effort"]["saturated_steps"] > 0 and ptp_mm(loud) > 0.2


def test_cli_analyze_prints_the_margins_and_exits_by_stability() -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["analyze", PAPER.format("incremental")])
    assert res.exit_code == 0, res.output
    assert "delay margin, all drives [ms]" in res.output and "stable" in res.output
    res = runner.invoke(app, ["analyze", PAPER.format("absolute"), "--set", "plant.current_lag=0.01"])
    assert res.exit_code == 1 and "UNSTABLE" in res.output
    # The model-free observer loses the loop at a fifth of that lag (the model-based one holds it).
    for observer, code in (("triple_integrator", 1), ("model", 0)):
        res = runner.invoke(app, ["analyze", PAPER.format("absolute"), "--set", "plant.current_lag=0.002",
                                  "--set", f"controller.observer.type={observer}"])
        assert res.exit_code == code, res.output
    res = runner.invoke(app, ["analyze", PAPER.format("psd")])
    assert res.exit_code == 2 and "psd is not supported" in res.output
    res = runner.invoke(app, ["analyze", "--pose", "0.1,zero,0"])
    assert res.exit_code == 2 and "--pose" in res.output
