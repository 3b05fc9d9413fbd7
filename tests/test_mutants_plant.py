"""Known-answer tests of gpcbench/plant.py that mutation testing showed missing (README "Hardening")."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.integrate

from gpcbench.errors import SimulationError
from gpcbench.plant import DriveParameters, FrictionParameters, Plant
from gpcbench.robot import RobotParameters, SlidingStar

DT = 0.02  # the paper's sample time [s]
HORIZONTAL = SlidingStar(RobotParameters(vertical=False))


def test_friction_force_is_coulomb_plus_viscous_and_names_a_wrong_shape() -> None:
    # F_c = 3 N, b_v = 20 N s/m; at |v| = 0.1 m/s >> v_eps the smooth sign is +-1: -(3 + 2) N.
    plant = Plant(HORIZONTAL, DT, friction=FrictionParameters(coulomb=3.0, viscous=20.0))
    np.testing.assert_allclose(plant.friction_force([0.1, -0.1, 0.0, 0.2]), [-5.0, 5.0, 0.0, -7.0], atol=1e-12)
    with pytest.raises(ValueError, match=r"^drive_velocity: expected \(4,\), got \(3,\)"):
        plant.friction_force([0.1, 0.0, 0.0])


def test_true_drive_velocities_are_the_jacobian_times_the_platform_velocity() -> None:
    y0, v0 = np.array([0.02, -0.01, math.radians(2.0)]), np.array([0.05, -0.03, 0.2])
    plant = Plant(HORIZONTAL, DT)
    plant.reset(y0, v0)
    np.testing.assert_allclose(plant.true_drive_velocities(), HORIZONTAL.jacobian(y0) @ v0, rtol=1e-14)
    # ... and the rate of change of the true drive positions (central difference over +-1 sample).
    before = plant.true_drive_positions()
    plant.step(np.zeros(4))
    middle_v = plant.true_drive_velocities()
    plant.step(np.zeros(4))
    rate = (plant.true_drive_positions() - before) / (2 * DT)
    np.testing.assert_allclose(rate, middle_v, rtol=0, atol=1e-4 * np.max(np.abs(middle_v)))


def test_derivative_names_the_argument_of_the_wrong_shape_for_its_state_size() -> None:
    plant, lagged = Plant(HORIZONTAL, DT), Plant(HORIZONTAL, DT, drives=DriveParameters(current_lag=1e-3))
    with pytest.raises(ValueError, match=r"^state: expected \(6,\), got \(10,\)"):
        plant.derivative(np.zeros(10), np.zeros(4))
    with pytest.raises(ValueError, match=r"^state: expected \(10,\), got \(6,\)"):
        lagged.derivative(np.zeros(6), np.zeros(4))
    with pytest.raises(ValueError, match=r"^force: expected \(4,\), got \(3,\)"):
        plant.derivative(np.zeros(6), np.zeros(3))


def test_a_failed_reference_integration_is_a_simulation_error_with_the_time_and_the_solver_message(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Fault injection: DOP853 gives up (a step size under the float spacing, say) after two good samples.
    plant = Plant(HORIZONTAL, DT, integrator="solve_ivp")
    plant.step(np.zeros(4))
    plant.step(np.zeros(4))
    failed = SimpleNamespace(success=False, message="Required step size is less than spacing between numbers.")
    monkeypatch.setattr(scipy.integrate, "solve_ivp", lambda *args, **kwargs: failed)
    with pytest.raises(SimulationError, match=r"^solve_ivp failed at t = 0\.0400 s: Required step size is less"):
        plant.step(np.zeros(4))
