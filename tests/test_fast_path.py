"""The fast paths equal the straightforward implementations (no timings here: see benchmarks/).

Each fast path of the controller step and the loop is checked against a plain
implementation written out below or against the existing public function it replaces:
the batched difference linearization against the one-call-per-point one, the
controller's F, G against ``prediction_matrices``, the LAPACK solve against numpy QR, the
reference lookups against the trajectory, and the whole ``GPCController.step`` against
a reference step written plainly with numpy QR and scipy ``expm`` (both variants, N = 10).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from gpcbench.control.gpc import GPCController
from gpcbench.control.linearize import batch_of, difference_coefficients, difference_decomposition, evaluator
from gpcbench.control.model import RobotModel
from gpcbench.control.predict import prediction_matrices
from gpcbench.control.solve import SquareRootSolver
from gpcbench.preview import SampledReference
from gpcbench.robot import SlidingStar
from gpcbench.safety import SafetyLimits, SafetyMonitor
from gpcbench.trajectory import SCurve

DT = 0.02
ROBOT = SlidingStar()


def poses(n, seed=0, scale=(0.1, 0.1, 0.15)):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 3)) * np.array(scale)


def velocities(n, seed=1, scale=(0.5, 0.5, 2.0)):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 3)) * np.array(scale)


def rel(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


# --------------------------------------------------------------------------- linearization


@pytest.mark.parametrize(
    "ydot",
    [
        [0.3, -0.2, 1.1],
        [0.0, -0.2, 1.1],  # exact zero: the point is reused, plus the kappa point
        [0.3, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [1e-10, -0.2, -3e-9],  # below kappa
        [-1e-12, 0.0, 2.0],
        [-0.0, 0.3, -0.0],  # negative zeros
    ],
)
def test_batched_difference_equals_the_pointwise_one_bit_for_bit(ydot):
    """The model's drift_batch gives the linearization of a loop over its drift, bit for bit."""
    model = RobotModel(ROBOT)
    fe = evaluator(model.drift, 3, finite=False)
    for y in poses(10, seed=10):
        v = np.array(ydot)
        a1, a2 = difference_coefficients(batch_of(fe), fe, y, v, 1e-8)
        b1, b2 = difference_coefficients(model.drift_batch, fe, y, v, 1e-8)
        np.testing.assert_array_equal(b1, a1)
        np.testing.assert_array_equal(b2, a2)
        assert not b1.any()  # f(y, 0) = 0: a1 = 0 (paper eq. 12)
        np.testing.assert_allclose(b2 @ v, model.drift(y, v), rtol=1e-13, atol=1e-15)


def test_batched_difference_handles_a_drift_with_a_position_part():
    """A drift with f(y, 0) != 0 adds the position differences; a bad batch result is refused."""

    def f(y, v):
        return np.array([np.sin(y[0]) + v[0] * v[1], y[1] * y[2] + v[2] ** 2, v[0]])

    def fb(y, V):
        return np.array([f(y, v) for v in V])

    fe = evaluator(f, 3)
    y, v = np.array([0.3, -0.2, 0.5]), np.array([1.5, 0.0, 0.7])
    a1, a2 = difference_decomposition(f, y, v)
    b1, b2 = difference_coefficients(fb, fe, y, v, 1e-8)
    np.testing.assert_array_equal(b1, a1)
    np.testing.assert_array_equal(b2, a2)
    assert b1.any()
    np.testing.assert_allclose(b1 @ y + b2 @ v, f(y, v) - f(np.zeros(3), np.zeros(3)), rtol=1e-12)
    with pytest.raises(ValueError, match=r"drift_batch\(y, V\): expected a result of shape"):
        difference_coefficients(lambda y, V: np.zeros(3), fe, y, v, 1e-8)


# --------------------------------------------------------------------------- prediction, solve


@pytest.mark.parametrize("variant", ["absolute", "incremental"])
@pytest.mark.parametrize(("N", "No", "Nu"), [(10, 1, 9), (10, 0, 10), (20, 0, 20), (50, 2, 30)])
def test_controller_prediction_buffers_equal_prediction_matrices(variant, N, No, Nu):
    inc = variant == "incremental"
    ctrl = GPCController(RobotModel(ROBOT), DT, prediction_horizon=N, insensitivity_horizon=No,
                         control_horizon=Nu, variant=variant)
    rng = np.random.default_rng(11)
    A = np.eye(ctrl.nx) + 0.02 * rng.normal(size=(ctrl.nx, ctrl.nx))
    B = 0.01 * rng.normal(size=(ctrl.nx, 4))
    F, G = ctrl._default.predictor.build(A, B, ctrl._C)
    F_ref, G_ref = prediction_matrices(A, B, ctrl._C, N, No=No, Nu=Nu, incremental=inc)
    np.testing.assert_array_equal(F, F_ref)
    np.testing.assert_array_equal(G, G_ref)
    # And the textbook definition with matrix_power (eq. 24).
    C = ctrl._C
    for r, j in enumerate(range(No + 1, N + 1)):
        np.testing.assert_allclose(F[r * 3:(r + 1) * 3], C @ np.linalg.matrix_power(A, j),
                                   rtol=1e-12, atol=1e-14)
        for i in range(Nu):
            if not inc and i == Nu - 1:
                blk = sum(C @ np.linalg.matrix_power(A, j - 1 - m) @ B for m in range(i, j))
            else:
                blk = C @ np.linalg.matrix_power(A, j - 1 - i) @ B if i < j else 0.0
            np.testing.assert_allclose(G[r * 3:(r + 1) * 3, i * 4:(i + 1) * 4], blk,
                                       rtol=1e-12, atol=1e-14)


def numpy_qr_solve(F, G, x, w, qy, qu):
    """Textbook square-root solve: np.linalg.qr of [Qy G; Qu], then R1 u = Q1ᵀ b."""
    A = np.vstack([qy[:, None] * G, np.diag(qu)])
    b = np.concatenate([qy * (w - F @ x), np.zeros(G.shape[1])])
    Q, R = np.linalg.qr(A)
    u = scipy.linalg.solve_triangular(R, Q.T @ b)
    res = A @ u - b
    return u, float(res @ res)


@pytest.mark.parametrize(("R", "M", "qu"), [(27, 36, 5e-6), (30, 40, 1e-6), (150, 200, 1e-2),
                                            (27, 36, 1.0)])
def test_lapack_solve_equals_numpy_qr(R, M, qu):
    rng = np.random.default_rng(R + M)
    F = rng.normal(size=(R, 9))
    G = np.tril(rng.normal(scale=0.05, size=(R, M)), k=4)
    x, w = rng.normal(size=9), rng.normal(size=R)
    qy, qu_vec = rng.uniform(0.5, 2.0, R), np.full(M, qu)
    solver = SquareRootSolver(R, M, qy, qu_vec)
    for _ in range(2):  # the buffers are reused
        u, cost, fallback = solver.solve(F, G, x, w)
        u_ref, cost_ref = numpy_qr_solve(F, G, x, w, qy, qu_vec)
        assert not fallback
        assert rel(u, u_ref) < 1e-10
        assert abs(cost - cost_ref) <= 1e-10 * cost_ref
        # The same as LAPACK's one-call least squares.
        A = np.vstack([qy[:, None] * G, np.diag(qu_vec)])
        b = np.concatenate([qy * (w - F @ x), np.zeros(M)])
        assert rel(u, scipy.linalg.lstsq(A, b, lapack_driver="gelsy")[0]) < 1e-10


def test_lapack_solve_falls_back_when_singular():
    rng = np.random.default_rng(3)
    F, G = rng.normal(size=(6, 4)), rng.normal(size=(6, 8))  # 8 unknowns, 6 rows, qu = 0
    solver = SquareRootSolver(6, 8, np.ones(6), np.zeros(8))
    u, cost, fallback = solver.solve(F, G, np.ones(4), np.ones(6))
    assert fallback
    np.testing.assert_allclose(u, np.linalg.pinv(G) @ (np.ones(6) - F @ np.ones(4)), atol=1e-10)


# --------------------------------------------------------------------------- whole step


def reference_step(model, variant, x_hat, w, u_prev, N, No, Nu, qy, qu, series_order=None):
    """One GPC step written plainly: paper eqs. (4)-(30) with numpy QR and scipy expm.

    Difference linearization with one drift call per path point, g = M⁻¹Jᵀ by
    numpy.linalg.solve, the model by np.block, ZOH by expm (or the series summed term by
    term), F and G by matrix_power, the QR by np.linalg.qr.
    """
    robot = model.robot
    inc = variant == "incremental"
    y, v = x_hat[:3], x_hat[3:6]
    # a2 column j: [f(y, 0_<j, v_j, v_>j) - f(y, 0_<=j, v_>j)] / v_j (eq. 8); a1 = 0 (eq. 12).
    a2 = np.zeros((3, 3))
    for j in range(3):
        hi, lo = v.copy(), v.copy()
        hi[:j] = 0.0
        lo[: j + 1] = 0.0
        a2[:, j] = (robot.drift(y, hi) - robot.drift(y, lo)) / v[j]
    g = np.linalg.solve(robot.mass_matrix(y), robot.jacobian(y).T)
    Z, eye = np.zeros((3, 3)), np.eye(3)
    if inc:
        Ac = np.block([[Z, eye, Z], [Z, Z, eye], [Z, Z, a2]])
        Bc = np.vstack([np.zeros((3, 4)), np.zeros((3, 4)), g])
        x = x_hat
    else:
        Ac = np.block([[Z, eye], [Z, a2]])
        Bc = np.vstack([np.zeros((3, 4)), g])
        x = x_hat[:6]
    nx = Ac.shape[0]
    aug = np.zeros((nx + 4, nx + 4))
    aug[:nx, :nx], aug[:nx, nx:] = Ac, Bc
    if series_order is None:
        E = scipy.linalg.expm(aug * DT)
    else:
        E = sum(np.linalg.matrix_power(aug * DT, k) / math.factorial(k)
                for k in range(series_order + 1))
    A, B = E[:nx, :nx], E[:nx, nx:]
    C = np.hstack([eye, np.zeros((3, nx - 3))])
    F = np.vstack([C @ np.linalg.matrix_power(A, j) for j in range(No + 1, N + 1)])
    G = np.zeros(((N - No) * 3, Nu * 4))
    for r, j in enumerate(range(No + 1, N + 1)):
        for i in range(Nu):
            if not inc and i == Nu - 1:
                blk = sum(C @ np.linalg.matrix_power(A, j - 1 - m) @ B for m in range(i, j))
            else:
                blk = C @ np.linalg.matrix_power(A, j - 1 - i) @ B if i < j else 0.0
            G[3 * r : 3 * r + 3, 4 * i : 4 * i + 4] = blk
    qy_vec = np.full((N - No) * 3, qy)
    qu_vec = np.full(Nu * 4, qu)
    U, cost = numpy_qr_solve(F, G, x, w[No:].reshape(-1), qy_vec, qu_vec)
    u = u_prev + DT * U[:4] if inc else U[:4]
    actuator = u + model.gravity_scale * robot.gravity_drive_forces(y)
    predicted = (F @ x + G @ U).reshape(N - No, 3)
    return u, actuator, cost, predicted


@pytest.mark.parametrize("variant", ["absolute", "incremental"])
@pytest.mark.parametrize("discretization", ["zoh", "series"])
def test_whole_controller_step_equals_the_plain_reference(variant, discretization):
    N, No, Nu, qy, qu = 10, 1, 9, 1.0, 5e-6
    model = RobotModel(ROBOT, gravity_scale=0.9)
    ctrl = GPCController(model, DT, prediction_horizon=N, control_horizon=Nu,
                         insensitivity_horizon=No, output_weight=qy, input_weight=qu,
                         variant=variant, discretization=discretization)
    traj = SCurve()
    rng = np.random.default_rng(12)
    u_prev = np.zeros(4)
    for k in range(0, 200, 20):
        t = k * DT
        pos, vel, acc = traj.evaluate(t)
        x_hat = np.concatenate([pos, vel, acc]) + rng.normal(scale=1e-4, size=9)
        w = traj.preview(t, DT, N)
        out = ctrl.step(x_hat, w)
        u, actuator, cost, predicted = reference_step(
            model, variant, x_hat, w, u_prev, N, No, Nu, qy, qu,
            series_order=12 if discretization == "series" else None)
        assert rel(out.u, u) < 1e-10
        assert rel(out.actuator, actuator) < 1e-10
        assert abs(out.cost - cost) <= 1e-10 * max(cost, 1e-12)
        assert rel(out.predicted, predicted) < 1e-10
        assert set(out.stage_times) == {"composition", "linearization", "discretization",
                                        "prediction", "solve"}
        u_prev = out.u


# --------------------------------------------------------------------------- loop pieces


def test_sampled_reference_equals_the_trajectory():
    traj = SCurve(duration=1.0)
    grid = SampledReference(traj, DT, chunk=7)
    for k in range(-12, 80):  # settle phase (t < 0), block boundaries, the hold
        t = k * DT
        for got, want in zip(grid.evaluate(t), traj.evaluate(t), strict=True):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
        np.testing.assert_allclose(grid.preview(t, DT, 10), traj.preview(t, DT, 10),
                                   rtol=0, atol=1e-15)
    # Off the grid, arrays and other horizons are passed through.
    np.testing.assert_array_equal(grid.evaluate(0.0123)[0], traj.evaluate(0.0123)[0])
    np.testing.assert_array_equal(grid.evaluate(np.array([0.1, 0.2]))[0],
                                  traj.evaluate(np.array([0.1, 0.2]))[0])
    np.testing.assert_array_equal(grid.preview(0.0123, DT, 3), traj.preview(0.0123, DT, 3))
    np.testing.assert_allclose(grid.preview(0.2, DT, 4), traj.preview(0.2, DT, 4), atol=1e-15)
    # Lookups are fresh arrays, and attributes are forwarded.
    a = grid.preview(0.2, DT, 4)
    a[:] = 0.0
    assert np.any(grid.preview(0.2, DT, 4) != 0.0)
    assert grid.duration == traj.duration and SampledReference(grid, DT).trajectory is traj


def test_safety_clip_equals_np_clip():
    monitor = SafetyMonitor(SafetyLimits(max_drive_force=10.0))
    cmd = np.array([-30.0, -10.0, 3.0, 12.5])
    applied, saturated, reason = monitor.limit_command(cmd)
    np.testing.assert_array_equal(applied, np.clip(cmd, -10.0, 10.0))
    np.testing.assert_array_equal(saturated, [True, False, False, True])
    assert reason is None
    assert monitor.limit_command(np.array([np.nan, 0, 0, 0]))[2] is not None
    assert monitor.check_state(np.array([0.0, 0.0, np.inf]), np.zeros(4), 2.0, 0.0) is not None
    assert "stroke" in monitor.check_state(np.zeros(3), np.array([0.0, -0.3, 0.1, 0.0]), 2.0, 0.0)


def test_scene_templates_are_byte_identical_to_encoding_the_dicts():
    # The templates are generated from the dict builders; this checks the generator.
    from gpcbench.log import encode_message, scene

    rng = np.random.default_rng(14)
    for i in range(300):
        q = rng.normal(0.0, 0.1, 4)
        forces = rng.normal(0.0, 100.0, 4) * rng.choice([1.0, 0.0, 10.0], 4)
        if i % 7 == 0:
            forces[rng.integers(4)] = np.nan  # grey carriage, null-free colour
        if i % 11 == 0:
            q[0] = -0.0
        ref = rng.normal(0.0, 0.1, 2)
        if i % 13 == 0:
            ref[1] = np.nan
        t_ns = int(rng.integers(0, 10**12))
        assert scene.dynamic_scene_json(t_ns, q, 0.35, 0.3, forces, 160.0, ref) == encode_message(
            scene.dynamic_scene(t_ns, q, 0.35, 0.3, forces, 160.0, ref))
        x, z, psi = rng.normal(0.0, 0.1, 3)
        if i % 17 == 0:
            psi = np.nan
        assert scene.frame_transform_json(t_ns, x, z, psi) == encode_message(
            scene.frame_transform(t_ns, x, z, psi))
    with pytest.raises(ValueError, match="t_ns must be >= 0"):
        scene.dynamic_scene_json(-1, q, 0.35, 0.3, forces, 160.0, ref)


def test_the_joined_sample_templates_give_the_bytes_of_encoding_each_dict():
    # The recorder encodes a sample's nine messages in one MessageTemplates.format call; each must
    # be exactly encode_message(shape(*numbers)), whatever the numbers (non-finite, None, bools).
    from gpcbench.log import encode_message
    from gpcbench.log.encoding import MessageTemplates
    from gpcbench.log.recorder import SAMPLE_TOPICS

    templates = MessageTemplates([(topic.shape, topic.count) for topic in SAMPLE_TOPICS])
    assert templates.count == sum(topic.count for topic in SAMPLE_TOPICS) and templates.messages == 9
    rng = np.random.default_rng(17)
    specials = [np.nan, np.inf, -np.inf, None, True, False, 0, -0.0, 1e-300, 1e300, 5e-324, 2**53 + 1]
    for _ in range(300):
        numbers = [float(v) for v in rng.normal(0.0, 10.0 ** rng.integers(-9, 9), templates.count)]
        for i in rng.integers(0, templates.count, 6):
            numbers[i] = specials[rng.integers(len(specials))]
        got = templates.format(numbers)
        start = 0
        for topic, message in zip(SAMPLE_TOPICS, got, strict=True):
            assert message == encode_message(topic.shape(*numbers[start:start + topic.count])), topic.name
            start += topic.count
    with pytest.raises(ValueError, match="numbers"):
        templates.format(numbers[:-1])
    with pytest.raises(ValueError, match="no lists or strings"):
        templates.format([*numbers[:-1], "a,b"][:-1] + ["x"])
    with pytest.raises(ValueError, match="no lists or strings"):
        templates.format([*numbers[:-1], [1.0]])
