"""Tests of gpcbench.robot: kinematic and dynamic invariants, known answers, error paths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpcbench.control.model import RobotModel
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
        (lambda r: r.inverse_kinematics(np.zeros(2)), r"y: expected \(3,\), got \(2,\)"),
        (lambda r: r.jacobian(np.zeros((3, 1))), r"y: expected \(3,\), got \(3, 1\)"),
        (lambda r: r.jacobian_dot_ydot(Y, np.zeros(4)), r"ydot: expected \(3,\), got \(4,\)"),
        (lambda r: r.forward_kinematics(np.zeros(3)), r"q: expected \(4,\), got \(3,\)"),
        (lambda r: r.forward_kinematics(np.zeros(4), y_guess=[0, 0]), "y_guess"),
        (lambda r: r.forward_kinematics(np.zeros(4), tol=0.0), "tol"),
        (lambda r: r.forward_kinematics(np.zeros(4), max_iter=0), "max_iter"),
        (lambda r: r.consistency_residual([0, 0, 0]), r"q: expected \(4,\), got \(3,\)"),
        (lambda r: r.internal_force(Y, np.zeros(3)), r"drive_forces: expected \(4,\), got \(3,\)"),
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
        ({"a": 0.0}, r"RobotParameters\.a must be a finite number > 0, got 0.0"),
        ({"platform_mass": -1.0}, "platform_mass"),
        ({"screw_lead": 0.0}, "screw_lead"),
        ({"motor_inertia": -1e-6}, r"motor_inertia must be a finite number >= 0"),
        ({"gravity": float("inf")}, "gravity must be a finite number"),
        ({"b": "wide"}, "b must be a finite number > 0, got 'wide'"),
    ],
)
def test_bad_parameters_raise_value_error_naming_the_field(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RobotParameters(**kwargs)


def test_robot_needs_robot_parameters() -> None:
    with pytest.raises(ValueError, match="params must be a RobotParameters"):
        SlidingStar({"a": 0.35})  # type: ignore[arg-type]


# --------------------------------------------------------------------------- controller form: f, g, cond(J)

def sample_poses(n, seed=0, scale=(0.1, 0.1, 0.15)):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 3)) * np.array(scale)


def sample_velocities(n, seed=1, scale=(0.5, 0.5, 2.0)):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 3)) * np.array(scale)


def rel(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))




def test_drift_batch_equals_drift_bit_for_bit():
    for y in sample_poses(50):
        V = sample_velocities(5, seed=int(1e6 * abs(y[0])))
        V[1, 0] = 0.0  # zero components, as on the linearization path
        V[2, :2] = 0.0
        got = ROBOT.drift_batch(y, V)
        want = np.array([ROBOT.drift(y, v) for v in V])
        np.testing.assert_array_equal(got, want)
    # One pose per row.
    Y, V = sample_poses(20, seed=3), sample_velocities(20, seed=4)
    np.testing.assert_array_equal(
        ROBOT.drift_batch(Y, V), np.array([ROBOT.drift(y, v) for y, v in zip(Y, V, strict=True)])
    )


def test_drift_batch_checks_its_arguments():
    with pytest.raises(ValueError, match=r"ydot: expected \(n, 3\), got \(3,\)"):
        ROBOT.drift_batch(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="ydot must be finite"):
        ROBOT.drift_batch(np.zeros(3), np.full((2, 3), np.nan))
    with pytest.raises(ValueError, match="y must be finite"):
        ROBOT.drift_batch(np.array([0.0, np.inf, 0.0]), np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"y: expected \(2, 3\), got \(3, 3\)"):
        ROBOT.drift_batch(np.zeros((3, 3)), np.zeros((2, 3)))


def test_factored_drift_is_minus_minv_md_jt_h():
    """f(y, ẏ) = -M(y)⁻¹ m_d J(y)ᵀ h(y, ẏ), written with numpy.linalg.solve."""
    md = ROBOT.params.drive_mass
    for y, v in zip(sample_poses(30, seed=5), sample_velocities(30, seed=6), strict=True):
        want = -np.linalg.solve(
            ROBOT.mass_matrix(y), md * ROBOT.jacobian(y).T @ ROBOT.jacobian_dot_ydot(y, v)
        )
        assert rel(ROBOT.drift_batch(y, v[None])[0], want) < 1e-12


@pytest.mark.parametrize("scale", [1.0, 0.9])
def test_input_matrix_and_actuator_equal_the_plain_formulas(scale):
    model = RobotModel(ROBOT, gravity_scale=scale)
    for y in sample_poses(50, seed=7):
        g_plain = np.linalg.solve(ROBOT.mass_matrix(y), ROBOT.jacobian(y).T)
        assert rel(model.input_matrix(y), g_plain) < 1e-13
        np.testing.assert_array_equal(model.input_matrix(y), ROBOT.input_matrix(y))
        u = np.random.default_rng(8).normal(size=4) * 50
        # Same operations as u + gravity_scale * gravity_drive_forces(y): bit for bit.
        np.testing.assert_array_equal(model.to_actuator(u, y),
                                      u.copy() + scale * ROBOT.gravity_drive_forces(y))
        # Gravity forces: the minimum-norm solution of Jᵀ F = G.
        fg = np.linalg.pinv(ROBOT.jacobian(y).T) @ ROBOT.gravity(y)
        assert rel(ROBOT.gravity_drive_forces(y), fg) < 1e-12
    assert model.to_actuator(np.ones(4), np.zeros(3)).shape == (4,)
    with pytest.raises(ValueError, match="y must be finite"):
        model.to_actuator(np.zeros(4), np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"u: expected \(4,\), got \(3,\)"):
        model.to_actuator(np.zeros(3), np.zeros(3))


def test_generalized_inputs_keep_their_path():
    model = RobotModel(ROBOT, inputs="generalized")
    y = sample_poses(1)[0]
    np.testing.assert_allclose(model.input_matrix(y), np.linalg.inv(ROBOT.mass_matrix(y)),
                               rtol=1e-14)


def svd_condition_number(jac):
    s = np.linalg.svd(jac, compute_uv=False)
    return s[0] / s[-1]


def test_closed_form_condition_number_equals_the_svd():
    for y in sample_poses(500, seed=9, scale=(0.15, 0.15, 0.5)):
        assert abs(ROBOT.condition_number(y) / svd_condition_number(ROBOT.jacobian(y)) - 1) < 1e-12


@pytest.mark.parametrize("inputs", ["drives", "generalized"])
@pytest.mark.parametrize("feedforward", [True, False])
def test_actuator_map_is_the_affine_map_the_controller_applies(inputs: str, feedforward: bool) -> None:
    # The constrained GPC writes its force limits through F = P u + f0; it must be to_actuator exactly.
    model = RobotModel(ASYMMETRIC, inputs=inputs, gravity_scale=1.1, gravity_feedforward=feedforward)
    y = np.array([0.02, -0.03, 0.05])
    P, f0 = model.actuator_map(y)
    np.testing.assert_allclose(f0, model.gravity_forces(y) if feedforward else np.zeros(4), atol=1e-12)
    assert (P is None) == (inputs == "drives")
    rng = np.random.default_rng(3)
    for u in rng.normal(scale=20.0, size=(3, model.nu)):
        mapped = (u if P is None else P @ u) + f0
        np.testing.assert_allclose(mapped, model.to_actuator(u, y), rtol=1e-12, atol=1e-9)
    if P is not None:  # the minimum-norm distribution: J^T P = I, so the forces realise u exactly
        np.testing.assert_allclose(ASYMMETRIC.jacobian(y).T @ P, np.eye(3), atol=1e-12)
        assert P.shape == (4, 3) and P.dtype == np.float64


@pytest.mark.parametrize("method", ["drive_velocity", "jacobian_dot_ydot"])
def test_velocity_maps_name_the_argument_of_the_wrong_shape(method):
    # A user who passes a (4,) vector learns which argument was wrong and what was expected.
    call = getattr(ROBOT, method)
    with pytest.raises(ValueError, match=r"^y: expected \(3,\), got \(4,\)"):
        call(np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match=r"^ydot: expected \(3,\), got \(2,\)"):
        call(np.zeros(3), np.zeros(2))


def test_in_workspace_names_its_arguments_and_accepts_a_zero_half_width():
    with pytest.raises(ValueError, match=r"^y: expected \(3,\)"):
        ROBOT.in_workspace(np.zeros(2))
    with pytest.raises(ValueError, match=r"^limits: expected \(3,\)"):
        ROBOT.in_workspace(np.zeros(3), [0.1, 0.1])
    # A zero half-width is a valid (degenerate) limit: the pose must sit exactly on it.
    assert ROBOT.in_workspace([0.05, 0.0, 0.0], [0.1, 0.1, 0.0])
    assert not ROBOT.in_workspace([0.05, 0.0, 1e-9], [0.1, 0.1, 0.0])
    with pytest.raises(ValueError, match="limits must be >= 0"):
        ROBOT.in_workspace(np.zeros(3), [0.1, -0.1, 0.1])


def test_repr_names_the_robot_and_its_parameters():
    text = repr(ASYMMETRIC)
    assert text.startswith("SlidingStar(RobotParameters(") and "a=0.3" in text
