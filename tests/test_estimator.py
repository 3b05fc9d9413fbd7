"""The model-based observer (control/estimator.py), the observer report and the discrete increment form."""

from __future__ import annotations

import numpy as np
import pytest

import gpcbench
from gpcbench.build import build_model, build_observer, build_plant, build_robot
from gpcbench.control.compose import continuous_model
from gpcbench.control.discretize import discrete_increment, discretize
from gpcbench.control.estimator import DisturbanceObserver, input_of, measurement_covariance
from gpcbench.control.gpc import GPCController
from gpcbench.control.observer import TripleIntegratorObserver, observer_report
from gpcbench.experiment import simulate_experiment

PAPER = "configs/paper/{}.yaml"
DT = 0.02


def _poles(cfg) -> np.ndarray:
    p = build_observer(cfg).poles
    return np.sort_complex(np.asarray(p))


@pytest.mark.parametrize("knob", [
    "controller.observer.disturbance_rate", "controller.observer.rotation_disturbance_rate",
    "controller.observer.force_noise", "controller.observer.rotation_force_noise",
    "plant.encoders.counts_per_rev", "plant.encoders.noise"])
def test_each_knob_times_ten_moves_the_observer_poles(knob: str) -> None:
    # From a base where every knob is on (the defaults have no white force and no encoder noise).
    base = gpcbench.replace(gpcbench.load_config(PAPER.format("absolute")), **{
        "controller.observer": {"type": "model", "force_noise": 0.1, "rotation_force_noise": 0.01},
        "plant.encoders.noise": 0.5})
    value = base
    for part in knob.split("."):
        value = getattr(value, part)
    scaled = gpcbench.replace(base, **{knob: type(value)(value * 10)})
    before, after = _poles(base), _poles(scaled)
    assert np.abs(after - before).max() > 1e-2, (knob, before, after)
    assert np.abs(after).max() < 1.0 and np.abs(before).max() < 1.0


def test_the_observer_recovers_state_and_force_on_its_own_model() -> None:
    # The robot's model at rest (a1 = a2 = 0, g = M⁻¹Jᵀ) simulated exactly under ZOH, random drive
    # forces and an unknown constant generalized force d: the estimate converges to the state and
    # to δ = M⁻¹ d from a wrong start, noise-free, to rounding.
    cfg = gpcbench.load_config(PAPER.format("absolute"))
    robot = build_robot(cfg)
    model = build_model(cfg, robot)
    pose = np.zeros(3)
    g, M = model.input_matrix(pose), robot.mass_matrix(pose)
    zero = np.zeros((3, 3))
    lin = lambda y, v: (zero, zero, g, None)  # noqa: E731
    R = measurement_covariance(robot.jacobian(pose), 1e-6)
    obs = DisturbanceObserver(3, 4, DT, lin, lambda f, y: input_of(model, f, pose), R, M, 3.0, 0.0)
    d = np.array([2.0, -5.0, 0.3])  # N, N, N m
    delta = np.linalg.solve(M, d)
    Ac, Bc, _ = continuous_model(zero, zero, np.hstack([g, np.eye(3)]))
    A, B = discretize(Ac, Bc, DT, method="zoh")
    rng = np.random.default_rng(1)
    x = np.r_[1e-3, -2e-3, 1e-3, 0, 0, 0]
    obs.reset(np.zeros(3))
    f0 = model.to_actuator(np.zeros(4), pose)
    for _ in range(120):
        x_hat = obs.step(x[:3])
        force = f0 + rng.normal(0.0, 5.0, 4)
        obs.update(force)
        u = force - f0
        x = A @ x + B @ np.r_[u, delta]
    u_prev = u
    x_hat = obs.step(x[:3])
    np.testing.assert_allclose(x_hat[:3], x[:3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(x_hat[3:6], x[3:6], rtol=0, atol=1e-9)
    np.testing.assert_allclose(obs.disturbance, delta, rtol=1e-8)
    # ÿ̂ is the acceleration before the sample: g u(k-1) + δ.
    np.testing.assert_allclose(x_hat[6:], g @ u_prev + delta, rtol=1e-8)


def test_the_model_based_observer_removes_the_offset_and_matches_the_truth() -> None:
    # Incremental GPC with the default observer and increment, the paper's mismatch plus a constant
    # external force: no offset, and the estimate within a count of the true pose.
    cfg = gpcbench.replace(gpcbench.load_config(PAPER.format("incremental")), **{
        "controller.observer": {"type": "model"}, "controller.increment": "discrete",
        "plant.external_force": [3.0, -4.0, 0.0]})
    m = simulate_experiment(cfg).metrics
    assert m["status"] == "completed" and m["warnings"] == []
    assert m["tracking"]["steady_state_position_mm"] < 0.005
    assert m["health"]["estimate_error_rms_mm"] < 1.67e-3
    assert m["observer"]["type"] == "model" and m["observer"]["poles_abs_max"] < 1.0


def test_true_state_observer_feeds_the_plant_state() -> None:
    cfg = gpcbench.replace(gpcbench.load_config(PAPER.format("absolute")), **{
        "controller.observer": {"type": "true_state"}, "simulation.duration": 1.0})
    sim = simulate_experiment(cfg)
    np.testing.assert_array_equal(sim.estimate[:, :3], sim.outputs)
    assert sim.metrics["observer"] == {"type": "true_state", "poles_abs_max": None, "step_settling_ms": None,
                                       "step_overshoot_pct": None}


def test_kalman_stays_the_name_of_the_triple_integrator() -> None:
    cfg = gpcbench.replace(gpcbench.load_config(PAPER.format("absolute")),
                           **{"controller.observer": {"type": "kalman"}})
    assert isinstance(build_observer(cfg), TripleIntegratorObserver)


def test_observer_report_of_the_triple_integrator_shows_its_ringing() -> None:
    # The old default: poles at -0.268 (the sampled triple integrator's zero), 18 % overshoot.
    r = observer_report(TripleIntegratorObserver(3, DT), DT)
    assert r["poles_abs_max"] == pytest.approx(0.268, abs=1e-3)
    assert r["step_overshoot_pct"] == pytest.approx(17.7, abs=0.5)


# --------------------------------------------------------------------------- the discrete increment
@pytest.fixture(scope="module")
def nominal():
    """The nominal horizontal robot as the plant: no friction, no lag, no mismatch, at the centre."""
    cfg = gpcbench.replace(gpcbench.load_config(PAPER.format("incremental")), **{
        "robot.configuration": "horizontal", "plant.gravity_model_error": 0.0,
        "plant.friction": {"coulomb": 0.0, "viscous": 0.0, "stiction": 0.0}})
    robot = build_robot(cfg)
    return cfg, robot, build_model(cfg, robot)


@pytest.mark.parametrize("inputs", ["drives", "generalized"])
def test_discrete_increment_predicts_the_plant_response_to_a_pulse(nominal, inputs: str) -> None:
    cfg, robot, _ = nominal
    cfg = gpcbench.replace(cfg, **{"controller.inputs": inputs})
    model = build_model(cfg, robot)
    # kappa far below the default: at rest the difference linearization's a2 is O(kappa), which
    # the plant (drift quadratic in the velocity) does not have.
    ctrl = GPCController(model, DT, variant="incremental", increment="discrete", kappa=1e-14)
    pose, nu, N = np.zeros(3), model.nu, 10
    a1, a2, g, _ = ctrl.linearize(pose, np.zeros(3))
    Ac, Bc, _ = continuous_model(a1, a2, np.eye(3))
    A2, Bacc = discretize(Ac, Bc, DT, method="zoh")
    A_xi, B_xi = discrete_increment(A2, Bacc, np.hstack([a1, a2]), g, DT)
    # A one-sample pulse of ũ: u steps to dt·ũ and stays. Small, so that the plant's quadratic
    # velocity terms are ~1e-10 of the response.
    rate = np.linspace(1.0, -0.5, nu) * 1e-9 / DT
    xi = A_xi @ np.zeros(9) + B_xi @ rate
    predicted = [xi[:3]]
    for _ in range(N - 1):
        xi = A_xi @ xi
        predicted.append(xi[:3])
    plant = build_plant(gpcbench.replace(cfg, **{"plant.current_lag": 0.0}))
    plant.reset(pose)
    force = model.to_actuator(DT * rate, pose)
    response = []
    for _ in range(N):
        plant.step(force)
        response.append(plant.y - pose)
    predicted_arr, response_arr = np.array(predicted), np.array(response)
    scale = np.abs(response_arr).max()
    assert scale > 0
    assert np.abs(predicted_arr - response_arr).max() < 1e-9 * scale
    # The paper's continuous form treats ũ as held with u ramping: it predicts less motion.
    cont = GPCController(model, DT, variant="incremental", increment="continuous", kappa=1e-14)
    Ac3, Bc3, _ = continuous_model(a1, a2, g, incremental=True)
    A3, B3 = discretize(Ac3, Bc3, DT, method="zoh")
    first = (B3 @ rate)[:3]
    assert cont.increment == "continuous"
    assert np.abs(response_arr[0]).max() > 2.5 * np.abs(first).max()


def test_discrete_increment_is_the_velocity_form_without_drift() -> None:
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    A_xi, B_xi = discrete_increment(A, B, np.zeros((1, 2)), np.array([[2.0, 1.0]]), 0.1)
    np.testing.assert_array_equal(A_xi, [[1.0, 0.1, 0.005], [0.0, 1.0, 0.1], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(B_xi, 0.1 * np.array([[0.01, 0.005], [0.2, 0.1], [2.0, 1.0]]), rtol=1e-15)


def test_config_increment_reaches_the_controller() -> None:
    from gpcbench.build import build_experiment

    for form in ("continuous", "discrete"):
        cfg = gpcbench.replace(gpcbench.load_config(PAPER.format("incremental")), **{"controller.increment": form})
        assert build_experiment(cfg).policy.controller.increment == form
    with pytest.raises(ValueError, match="increment"):
        GPCController(build_model(cfg, build_robot(cfg)), DT, increment="ramp")
