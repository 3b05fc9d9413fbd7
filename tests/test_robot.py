"""Tests of gpcbench.robot: kinematic and dynamic invariants, known answers, error paths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpcbench.robot import RobotParameters, SlidingStar

PSI_MAX = math.radians(10.0)
ROBOT = SlidingStar()
# a != b exercises the general formulas (the null space is no longer [1, -1, -1, 1]).
ASYMMETRIC = SlidingStar(RobotParameters(a=0.30, b=0.42, platform_mass=2.5, carriage_mass=1.1))

robots = st.sampled_from([ROBOT, ASYMMETRIC])
poses = st.builds(
    lambda x, z, psi: np.array([x, z, psi]),
    st.floats(-0.12, 0.12),
    st.floats(-0.12, 0.12),
    st.floats(-PSI_MAX, PSI_MAX),
)
velocities = st.builds(
    lambda xd, zd, psid: np.array([xd, zd, psid]),
    st.floats(-0.5, 0.5),  # m/s
    st.floats(-0.5, 0.5),
    st.floats(-2.0, 2.0),  # rad/s
)
forces = st.builds(np.array, st.lists(st.floats(-160.0, 160.0), min_size=4, max_size=4))
property_test = settings(max_examples=60, deadline=None)


# ---------------------------------------------------------------- kinematics
@property_test
@given(robot=robots, y=poses)
def test_forward_kinematics_inverts_inverse_kinematics(robot: SlidingStar, y: np.ndarray) -> None:
    y_fk, residual = robot.forward_kinematics(robot.inverse_kinematics(y))
    np.testing.assert_allclose(y_fk, y, rtol=0, atol=1e-9)
    assert residual < 1e-12


@property_test
@given(robot=robots, y=poses)
def test_forward_kinematics_converges_from_a_perturbed_warm_start(
    robot: SlidingStar, y: np.ndarray
) -> None:
    guess = y + np.array([0.02, -0.015, math.radians(4.0)])  # 2 cm and 4 deg off
    # Quadratic convergence: 6 Gauss-Newton steps are plenty from this far away.
    y_fk, residual = robot.forward_kinematics(
        robot.inverse_kinematics(y), y_guess=guess, max_iter=6
    )
    np.testing.assert_allclose(y_fk, y, rtol=0, atol=1e-9)
    assert residual < 1e-12


def test_forward_kinematics_of_inconsistent_drives_is_the_least_squares_pose() -> None:
    y = np.array([0.03, -0.05, 0.1])
    offset = 0.5e-3  # a 0.5 mm zero error on encoder 1
    q = ROBOT.inverse_kinematics(y) + np.array([offset, 0.0, 0.0, 0.0])
    y_ls, residual = ROBOT.forward_kinematics(q)
    r = ROBOT.inverse_kinematics(y_ls) - q
    # Optimality: the residual is orthogonal to the range of J, i.e. along n.
    np.testing.assert_allclose(ROBOT.jacobian(y_ls).T @ r, 0.0, atol=1e-15)
    # To first order the residual is the null-space part of the error, |n1| * offset.
    assert residual == pytest.approx(abs(ROBOT.null_space(y)[0]) * offset, rel=1e-3)
    assert np.linalg.norm(y_ls - y) < 2 * offset


@property_test
@given(robot=robots, y=poses)
def test_jacobian_matches_central_differences(robot: SlidingStar, y: np.ndarray) -> None:
    eps = 1e-6
    fd = np.column_stack(
        [
            (robot.inverse_kinematics(y + eps * e) - robot.inverse_kinematics(y - eps * e))
            / (2 * eps)
            for e in np.eye(3)
        ]
    )
    # Truncation eps^2/6 |q'''| ~ 1e-13 and rounding ~1e-16 |q| / eps ~ 1e-10: 1e-8 is safe.
    np.testing.assert_allclose(robot.jacobian(y), fd, rtol=0, atol=1e-8)


@property_test
@given(robot=robots, y=poses, ydot=velocities)
def test_jacobian_dot_ydot_matches_derivative_of_jacobian_along_ydot(
    robot: SlidingStar, y: np.ndarray, ydot: np.ndarray
) -> None:
    eps = 1e-6
    fd = (robot.jacobian(y + eps * ydot) - robot.jacobian(y - eps * ydot)) @ ydot / (2 * eps)
    # Same error budget as the Jacobian test, scaled by |ydot|^2 <= 4.5.
    np.testing.assert_allclose(robot.jacobian_dot_ydot(y, ydot), fd, rtol=0, atol=1e-7)


@property_test
@given(robot=robots, y=poses, ydot=velocities)
def test_drive_velocity_is_jacobian_times_ydot(
    robot: SlidingStar, y: np.ndarray, ydot: np.ndarray
) -> None:
    np.testing.assert_allclose(robot.drive_velocity(y, ydot), robot.jacobian(y) @ ydot, atol=1e-15)


@property_test
@given(robot=robots, y=poses)
def test_consistency_residual_vanishes_for_inverse_kinematics(
    robot: SlidingStar, y: np.ndarray
) -> None:
    q = robot.inverse_kinematics(y)
    assert abs(robot.consistency_residual(q)) < 1e-15
    offset = 1e-4
    shifted = robot.consistency_residual(q + np.array([offset, 0.0, 0.0, 0.0]))
    assert shifted == pytest.approx(-offset / (2 * robot.params.a), rel=1e-9)


def test_in_workspace_is_an_inclusive_box() -> None:
    assert ROBOT.in_workspace(np.array([0.12, -0.12, PSI_MAX]))
    assert not ROBOT.in_workspace(np.array([0.1201, 0.0, 0.0]))
    assert not ROBOT.in_workspace(np.array([0.0, 0.0, -1.01 * PSI_MAX]))
    assert ROBOT.in_workspace(np.array([0.2, 0.0, 0.0]), limits=(0.25, 0.1, 0.1))


# ---------------------------------------------------------------- statics
@property_test
@given(robot=robots, y=poses)
def test_gravity_drive_forces_balance_gravity_with_minimum_norm(
    robot: SlidingStar, y: np.ndarray
) -> None:
    f_g = robot.gravity_drive_forces(y)
    np.testing.assert_allclose(robot.jacobian(y).T @ f_g, robot.gravity(y), rtol=0, atol=1e-11)
    # Minimum norm: no component in the null space of J^T.
    assert abs(robot.internal_force(y, f_g)) < 1e-11


@property_test
@given(robot=robots, y=poses)
def test_null_space_is_a_unit_vector_annihilated_by_jacobian_transpose(
    robot: SlidingStar, y: np.ndarray
) -> None:
    n = robot.null_space(y)
    a, b = robot.params.a, robot.params.b
    np.testing.assert_allclose(robot.jacobian(y).T @ n, 0.0, atol=1e-15)
    assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-15)
    assert n[0] > 0
    np.testing.assert_allclose(n / n[0], [1.0, -1.0, -a / b, a / b], rtol=1e-14)


@property_test
@given(robot=robots, y=poses, nu=st.floats(-50.0, 50.0))
def test_internal_force_is_the_null_space_coordinate(
    robot: SlidingStar, y: np.ndarray, nu: float
) -> None:
    f = robot.gravity_drive_forces(y) + nu * robot.null_space(y)
    assert robot.internal_force(y, f) == pytest.approx(nu, abs=1e-11)


def test_reference_numbers_at_home_pose() -> None:
    """plant.md §2.3: the derived values at y = 0 for the proposed parameters."""
    y = np.zeros(3)
    assert ROBOT.params.drive_mass == pytest.approx(6.524, abs=1e-3)
    # Quoted to 2 decimals; plant.md truncates M[2, 2] = 0.1208 + 6.524 * 0.49 = 3.3177 to 3.31.
    np.testing.assert_allclose(ROBOT.mass_matrix(y), np.diag([16.05, 16.05, 3.32]), atol=5e-3)
    np.testing.assert_allclose(ROBOT.gravity(y), [0.0, 45.1, 0.0], atol=0.05)
    np.testing.assert_allclose(ROBOT.gravity_drive_forces(y), [22.6, 22.6, 0.0, 0.0], atol=0.05)
    np.testing.assert_allclose(ROBOT.null_space(y), [0.5, -0.5, -0.5, 0.5], atol=1e-15)
    assert ROBOT.condition_number(y) == pytest.approx(2.0, abs=0.03)


@property_test
@given(robot=robots, y=poses)
def test_condition_number_is_the_two_norm_condition_of_jacobian(
    robot: SlidingStar, y: np.ndarray
) -> None:
    assert robot.condition_number(y) == pytest.approx(np.linalg.cond(robot.jacobian(y)), rel=1e-12)


@property_test
@given(y=poses, ydot=velocities, f=forces)
def test_horizontal_configuration_has_no_gravity(
    y: np.ndarray, ydot: np.ndarray, f: np.ndarray
) -> None:
    flat = SlidingStar(RobotParameters(vertical=False))
    no_g = SlidingStar(RobotParameters(gravity=0.0))
    assert np.all(flat.gravity(y) == 0.0)
    assert np.all(flat.gravity_drive_forces(y) == 0.0)
    np.testing.assert_array_equal(flat.acceleration(y, ydot, f), no_g.acceleration(y, ydot, f))
    assert np.all(flat.acceleration(y, np.zeros(3), np.zeros(4)) == 0.0)


# ---------------------------------------------------------------- dynamics
@property_test
@given(robot=robots, y=poses)
def test_drift_vanishes_at_rest(robot: SlidingStar, y: np.ndarray) -> None:
    """Paper eq. (3): with gravity in the input, f(y, 0) = 0 for every pose."""
    assert np.all(robot.drift(y, np.zeros(3)) == 0.0)
    assert np.all(robot.coriolis(y, np.zeros(3)) == 0.0)


@property_test
@given(robot=robots, y=poses, ydot=velocities, f=forces, ext=velocities)
def test_acceleration_solves_the_equations_of_motion(
    robot: SlidingStar, y: np.ndarray, ydot: np.ndarray, f: np.ndarray, ext: np.ndarray
) -> None:
    jac = robot.jacobian(y)
    rhs = jac.T @ f + ext - robot.coriolis(y, ydot) - robot.gravity(y)
    expected = np.linalg.solve(robot.mass_matrix(y), rhs)
    np.testing.assert_allclose(
        robot.acceleration(y, ydot, f, ext), expected, rtol=1e-12, atol=1e-12
    )


@property_test
@given(robot=robots, y=poses, ydot=velocities, f=forces)
def test_controller_form_reproduces_the_dynamics(
    robot: SlidingStar, y: np.ndarray, ydot: np.ndarray, f: np.ndarray
) -> None:
    """y'' = f(y, y') + g(y) u with u = F - F_g (paper eqs. (1)-(3))."""
    u = f - robot.gravity_drive_forces(y)
    controller_form = robot.drift(y, ydot) + robot.input_matrix(y) @ u
    np.testing.assert_allclose(robot.acceleration(y, ydot, f), controller_form, atol=1e-11)
    np.testing.assert_allclose(
        robot.drift(y, ydot),
        -np.linalg.solve(robot.mass_matrix(y), robot.coriolis(y, ydot)),
        atol=1e-13,
    )


@property_test
@given(robot=robots, y=poses, ydot=velocities)
def test_kinetic_energy_sums_platform_and_drive_energies(
    robot: SlidingStar, y: np.ndarray, ydot: np.ndarray
) -> None:
    p = robot.params
    qdot = robot.jacobian(y) @ ydot
    expected = 0.5 * (
        p.platform_mass * (ydot[0] ** 2 + ydot[1] ** 2)
        + p.platform_rotational_inertia * ydot[2] ** 2
        + p.drive_mass * qdot @ qdot
    )
    assert robot.kinetic_energy(y, ydot) == pytest.approx(expected, rel=1e-12, abs=1e-15)
    mass = robot.mass_matrix(y)
    np.testing.assert_array_equal(mass, mass.T)
    assert np.all(np.linalg.eigvalsh(mass) > 0)


@property_test
@given(robot=robots, y=poses, ydot=velocities, f=forces)
def test_power_balance(robot: SlidingStar, y: np.ndarray, ydot: np.ndarray, f: np.ndarray) -> None:
    """dT/dt = y'^T (J^T F - G): checks that c is consistent with M (c = C(y, y') y')."""
    eps = 1e-6
    mdot = (robot.mass_matrix(y + eps * ydot) - robot.mass_matrix(y - eps * ydot)) / (2 * eps)
    yddot = robot.acceleration(y, ydot, f)
    dT = ydot @ robot.mass_matrix(y) @ yddot + 0.5 * ydot @ mdot @ ydot
    power = ydot @ (robot.jacobian(y).T @ f - robot.gravity(y))
    # Finite-difference error of mdot ~1e-9 kg/s times |ydot|^2 <= 4.5.
    assert dT == pytest.approx(power, abs=1e-7)


# ---------------------------------------------------------------- error paths
Y = np.zeros(3)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda r: r.inverse_kinematics(np.zeros(2)), r"y must have shape \(3,\)"),
        (lambda r: r.jacobian(np.zeros((3, 1))), r"y must have shape \(3,\)"),
        (lambda r: r.jacobian_dot_ydot(Y, np.zeros(4)), r"ydot must have shape \(3,\)"),
        (lambda r: r.forward_kinematics(np.zeros(3)), r"q must have shape \(4,\)"),
        (lambda r: r.forward_kinematics(np.zeros(4), y_guess=[0, 0]), "y_guess"),
        (lambda r: r.forward_kinematics(np.zeros(4), tol=0.0), "tol"),
        (lambda r: r.forward_kinematics(np.zeros(4), max_iter=0), "max_iter"),
        (lambda r: r.consistency_residual([0, 0, 0]), r"q must have shape \(4,\)"),
        (lambda r: r.internal_force(Y, np.zeros(3)), r"drive_forces must have shape \(4,\)"),
        (lambda r: r.acceleration(Y, Y, np.zeros(4), external=[1, 2]), "external"),
        (lambda r: r.acceleration(Y, Y, np.zeros(5)), "drive_forces"),
        (lambda r: r.mass_matrix([0.0, np.nan, 0.0]), "y must be finite"),
        (lambda r: r.in_workspace(Y, limits=(0.1, 0.1)), "limits"),
        (lambda r: r.in_workspace(Y, limits=(0.1, -0.1, 0.1)), "limits must be >= 0"),
    ],
)
def test_bad_arguments_raise_value_error_naming_them(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call(ROBOT)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"a": 0.0}, r"RobotParameters\.a must be > 0"),
        ({"platform_mass": -1.0}, "platform_mass"),
        ({"screw_lead": 0.0}, "screw_lead"),
        ({"motor_inertia": -1e-6}, r"motor_inertia must be >= 0"),
        ({"gravity": float("inf")}, "gravity must be finite"),
        ({"b": "wide"}, "b must be a real number"),
    ],
)
def test_bad_parameters_raise_value_error_naming_the_field(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RobotParameters(**kwargs)


def test_robot_needs_robot_parameters() -> None:
    with pytest.raises(ValueError, match="params must be a RobotParameters"):
        SlidingStar({"a": 0.35})  # type: ignore[arg-type]
