"""State-space GPC: prediction matrices, square-root solve, model composition, controller."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
import scipy.linalg

from gpcbench.control import (
    SOLVE_STAGES,
    ControllerModel,
    GPCController,
    GPCStep,
    continuous_model,
    discretize,
    prediction_matrices,
    solve_square_root,
)
from gpcbench.control.observer import KalmanObserver
from gpcbench.errors import DimensionError

DT = 0.02

# --------------------------------------------------------------------------- prediction


def random_model(rng, nx=4, nu=2, ny=2):
    A = rng.normal(size=(nx, nx))
    A *= 0.95 / max(abs(np.linalg.eigvals(A)))
    return A, rng.normal(size=(nx, nu)), rng.normal(size=(ny, nx))


def simulate_outputs(A, B, C, x0, U, N, No, Nu, incremental):
    """Brute force: x(k+1) = A x + B u step by step, outputs at j = No+1..N stacked."""
    nu = B.shape[1]
    blocks = U.reshape(Nu, nu)
    x, out = x0.copy(), []
    for k in range(N):
        if k < Nu:
            u = blocks[k]
        else:  # absolute: hold the last move; incremental: no further increments
            u = np.zeros(nu) if incremental else blocks[Nu - 1]
        x = A @ x + B @ u
        if k + 1 > No:
            out.append(C @ x)
    return np.concatenate(out)


def horizon_grid():
    for N in (1, 2, 5, 10):
        for No, Nu in itertools.product(sorted({0, 1, N - 1}), sorted({1, 2, N})):
            if No < N and Nu <= N:
                yield N, No, Nu


@pytest.mark.parametrize("incremental", [False, True])
@pytest.mark.parametrize(("N", "No", "Nu"), list(horizon_grid()))
def test_prediction_matrices_match_simulation(N, No, Nu, incremental):
    rng = np.random.default_rng(N * 100 + No * 10 + Nu)
    A, B, C = random_model(rng)
    F, G = prediction_matrices(A, B, C, N, No=No, Nu=Nu, incremental=incremental)
    assert F.shape == ((N - No) * 2, 4)
    assert G.shape == ((N - No) * 2, Nu * 2)
    for _ in range(3):
        x0, U = rng.normal(size=4), rng.normal(size=Nu * 2)
        expected = simulate_outputs(A, B, C, x0, U, N, No, Nu, incremental)
        np.testing.assert_allclose(F @ x0 + G @ U, expected, rtol=1e-11, atol=1e-12)


def test_prediction_blocks_are_markov_parameters():
    """Eq. (24): F rows C A^j, G block (j, i) = C A^{j-1-i} B (N = Nu, No = 0)."""
    rng = np.random.default_rng(0)
    A, B, C = random_model(rng, nx=3, nu=2, ny=1)
    N = 6
    F, G = prediction_matrices(A, B, C, N)
    mp = np.linalg.matrix_power
    for j in range(1, N + 1):
        np.testing.assert_allclose(F[j - 1], (C @ mp(A, j))[0], rtol=1e-12, atol=1e-14)
        for i in range(N):
            block = G[j - 1 : j, 2 * i : 2 * i + 2]
            ref = C @ mp(A, j - 1 - i) @ B if i < j else np.zeros((1, 2))
            np.testing.assert_allclose(block, ref, rtol=1e-12, atol=1e-14)


def test_prediction_long_horizon():
    rng = np.random.default_rng(2)
    A, B, C = random_model(rng, nx=6, nu=4, ny=3)
    N, No, Nu = 100, 97, 100  # planning setting: No = N - k
    F, G = prediction_matrices(A, B, C, N, No=No, Nu=Nu)
    x0, U = rng.normal(size=6), rng.normal(size=Nu * 4)
    expected = simulate_outputs(A, B, C, x0, U, N, No, Nu, False)
    np.testing.assert_allclose(F @ x0 + G @ U, expected, rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"N": 0}, r"prediction_horizon N must be an integer >= 1, got 0"),
        ({"N": 2.0}, r"prediction_horizon N must be an integer >= 1"),
        ({"N": True}, r"prediction_horizon N must be an integer"),
        ({"N": 5, "No": 5}, r"insensitivity_horizon No must be an integer in 0..N-1 \(N = 5\)"),
        ({"N": 5, "No": -1}, r"insensitivity_horizon No must be an integer in 0..N-1"),
        ({"N": 5, "Nu": 6}, r"control_horizon Nu must be an integer in 1..N \(N = 5\), got 6"),
        ({"N": 5, "Nu": 0}, r"control_horizon Nu must be an integer in 1..N"),
    ],
)
def test_prediction_invalid_horizons(kwargs, match):
    A, B, C = np.eye(2), np.ones((2, 1)), np.ones((1, 2))
    with pytest.raises(ValueError, match=match):
        prediction_matrices(A, B, C, **kwargs)


def test_prediction_invalid_shapes():
    with pytest.raises(ValueError, match=r"A: expected a square"):
        prediction_matrices(np.ones((2, 3)), np.ones((2, 1)), np.ones((1, 2)), 3)
    with pytest.raises(ValueError, match=r"B: expected \(2, n\), got \(3, 1\)"):
        prediction_matrices(np.eye(2), np.ones((3, 1)), np.ones((1, 2)), 3)
    with pytest.raises(ValueError, match=r"C: expected \(n, 2\), got \(1, 3\)"):
        prediction_matrices(np.eye(2), np.ones((2, 1)), np.ones((1, 3)), 3)


# --------------------------------------------------------------------------- solve


def stacked(F, G, x, w, qy, qu):
    qy = np.broadcast_to(np.asarray(qy, float), (G.shape[0],)) if np.ndim(qy) == 0 else qy
    qu = np.broadcast_to(np.asarray(qu, float), (G.shape[1],)) if np.ndim(qu) == 0 else qu
    A = np.vstack([qy[:, None] * G, np.diag(qu)])
    b = np.concatenate([qy * (w - F @ x), np.zeros(G.shape[1])])
    return A, b


def criterion(F, G, x, w, qy, qu, u):
    """Criterion (17) evaluated directly: ‖Qy(ŷ - w)‖² + ‖Qu u‖²."""
    e = np.asarray(qy) * (F @ x + G @ u - w)
    r = np.asarray(qu) * u
    return float(e @ e + r @ r)


def gpc_problem(rng, N=10, No=0, Nu=None, ny=3, nu=4):
    Nu = N if Nu is None else Nu
    Ac = np.zeros((2 * ny, 2 * ny))
    Ac[:ny, ny:] = np.eye(ny)
    Ac[ny:, ny:] = rng.uniform(-3, 3, (ny, ny))
    Bc = np.vstack([np.zeros((ny, nu)), rng.uniform(-0.3, 0.3, (ny, nu))])
    C = np.hstack([np.eye(ny), np.zeros((ny, ny))])
    A, B = discretize(Ac, Bc, DT)
    F, G = prediction_matrices(A, B, C, N, No=No, Nu=Nu)
    x = rng.normal(scale=0.05, size=2 * ny)
    w = rng.normal(scale=0.05, size=(N - No) * ny)
    return F, G, x, w


@pytest.mark.parametrize("qu", [1e-6, 3e-5, 1e-2, 1.0])
@pytest.mark.parametrize(("N", "No", "Nu"), [(10, 0, 10), (10, 1, 9), (5, 4, 5), (20, 0, 3)])
def test_solve_equals_lstsq_and_numpy_qr(N, No, Nu, qu):
    rng = np.random.default_rng(N + No + Nu)
    F, G, x, w = gpc_problem(rng, N, No, Nu)
    u, cost = solve_square_root(F, G, x, w, 1.0, qu)
    A, b = stacked(F, G, x, w, 1.0, qu)
    u_ref = np.linalg.lstsq(A, b, rcond=None)[0]
    np.testing.assert_allclose(u, u_ref, rtol=1e-9, atol=1e-9 * np.abs(u_ref).max())
    # The straightforward numpy QR path, eqs. (28)-(30).
    Q, R = np.linalg.qr(A)
    u_qr = scipy.linalg.solve_triangular(R, Q.T @ b)
    np.testing.assert_allclose(u, u_qr, rtol=1e-10, atol=1e-10 * np.abs(u_qr).max())
    # ‖c2‖² equals the criterion evaluated directly.
    direct = criterion(F, G, x, w, 1.0, qu, u)
    assert cost == pytest.approx(direct, rel=1e-9, abs=1e-18)


def test_solve_weight_vectors():
    rng = np.random.default_rng(4)
    F, G, x, w = gpc_problem(rng, N=4)
    qy3, qu4 = np.array([1.0, 2.0, 0.5]), np.array([1e-3, 2e-3, 3e-3, 4e-3])
    u, cost = solve_square_root(F, G, x, w, qy3, qu4)
    qy_full, qu_full = np.tile(qy3, 4), np.tile(qu4, 4)
    u_full, cost_full = solve_square_root(F, G, x, w, qy_full, qu_full)
    np.testing.assert_allclose(u, u_full, rtol=1e-13)
    A, b = stacked(F, G, x, w, qy_full, qu_full)
    np.testing.assert_allclose(u, np.linalg.lstsq(A, b, rcond=None)[0], rtol=1e-9)
    assert cost == pytest.approx(criterion(F, G, x, w, qy_full, qu_full, u), rel=1e-10)
    # w may also be given as (N - No, ny).
    u2, _ = solve_square_root(F, G, x, w.reshape(4, 3), qy3, qu4)
    np.testing.assert_allclose(u2, u, rtol=1e-14)


def test_rank_deficient_qu_zero_gives_min_norm_solution():
    """qu = 0 with 4 inputs and 3 outputs: R1 singular -> minimum-norm LS, never NaN."""
    rng = np.random.default_rng(7)
    F, G, x, w = gpc_problem(rng, N=10, ny=3, nu=4)
    assert np.linalg.matrix_rank(G) < G.shape[1]
    u, cost = solve_square_root(F, G, x, w, 1.0, 0.0)
    assert np.isfinite(u).all() and np.isfinite(cost)
    u_pinv = np.linalg.pinv(G, rcond=1e-12) @ (w - F @ x)
    np.testing.assert_allclose(u, u_pinv, rtol=1e-7, atol=1e-7 * np.abs(u_pinv).max())
    # G u = w - F x is solvable (G has full row rank), so the optimum is 0.
    assert cost == pytest.approx(criterion(F, G, x, w, 1.0, 0.0, u), abs=1e-20)
    assert cost < 1e-20
    # The regularized solution tends to the minimum-norm one as qu -> 0.
    u_small, _ = solve_square_root(F, G, x, w, 1.0, 1e-9)
    np.testing.assert_allclose(u_small, u_pinv, rtol=1e-4, atol=1e-4 * np.abs(u_pinv).max())


def test_qu_zero_full_rank_is_plain_least_squares():
    rng = np.random.default_rng(9)
    F, G, x, w = gpc_problem(rng, N=6, ny=3, nu=2)
    u, cost = solve_square_root(F, G, x, w, 1.0, 0.0)
    u_ref, *_ = np.linalg.lstsq(G, w - F @ x, rcond=None)
    np.testing.assert_allclose(u, u_ref, rtol=1e-8, atol=1e-8 * np.abs(u_ref).max())
    assert cost == pytest.approx(criterion(F, G, x, w, 1.0, 0.0, u), rel=1e-9)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"G": np.zeros((5, 4))}, r"G: expected \(6, n\), got \(5, 4\)"),
        ({"x": np.zeros(3)}, r"x: expected \(2,\), got \(3,\)"),
        ({"w": np.zeros(5)}, r"w: expected \(6,\), got \(5,\)"),
        ({"qy": -1.0}, r"qy must be finite and >= 0"),
        ({"qu": [1.0, -1.0]}, r"qu must be finite and >= 0"),
        (
            {"qu": [1.0, 1.0, 1.0]},
            r"qu: expected a scalar or \(nu,\) or \(4,\), got \(3,\)",
        ),
        ({"qy": np.ones((2, 3))}, r"qy: expected a scalar or \(ny,\) or \(6,\)"),
        ({"qy": "a"}, r"qy: expected a number"),
        ({"F": np.full((6, 2), np.nan)}, r"F must be finite"),
    ],
)
def test_solve_invalid_arguments(change, match):
    args = {"F": np.ones((6, 2)), "G": np.ones((6, 4)), "x": np.zeros(2), "w": np.zeros(6)}
    args |= {"qy": 1.0, "qu": 1.0}
    args.update(change)
    with pytest.raises(ValueError, match=match):
        solve_square_root(**args)


# --------------------------------------------------------------------------- composition


def test_continuous_model_absolute_and_incremental():
    rng = np.random.default_rng(11)
    a1, a2, g = rng.normal(size=(3, 3)), rng.normal(size=(3, 3)), rng.normal(size=(3, 4))
    y, yd, ydd, u, du = (rng.normal(size=s) for s in (3, 3, 3, 4, 4))
    Ac, Bc, C = continuous_model(a1, a2, g)
    assert Ac.shape == (6, 6) and Bc.shape == (6, 4) and C.shape == (3, 6)
    np.testing.assert_allclose(Ac @ np.r_[y, yd] + Bc @ u, np.r_[yd, a1 @ y + a2 @ yd + g @ u])
    np.testing.assert_array_equal(C @ np.r_[y, yd], y)
    # Incremental (eqs. 20-22): d/dt [y, ẏ, ÿ] = [ẏ, ÿ, a1 ẏ + a2 ÿ + g ũ].
    Ac, Bc, C = continuous_model(a1, a2, g, incremental=True)
    assert Ac.shape == (9, 9) and Bc.shape == (9, 4) and C.shape == (3, 9)
    np.testing.assert_allclose(
        Ac @ np.r_[y, yd, ydd] + Bc @ du, np.r_[yd, ydd, a1 @ yd + a2 @ ydd + g @ du]
    )
    np.testing.assert_array_equal(C @ np.r_[y, yd, ydd], y)


def test_continuous_model_affine_remainder():
    rng = np.random.default_rng(12)
    a1, a2, g = rng.normal(size=(2, 2)), rng.normal(size=(2, 2)), rng.normal(size=(2, 3))
    d = [0.5, -2.0]
    y, yd, u = rng.normal(size=2), rng.normal(size=2), rng.normal(size=3)
    Ac, Bc, C = continuous_model(a1, a2, g, d=d)
    assert Ac.shape == (5, 5)
    np.testing.assert_allclose(
        Ac @ np.r_[y, yd, 1.0] + Bc @ u, np.r_[yd, a1 @ y + a2 @ yd + d + g @ u, 0.0]
    )
    # Incremental: a constant d has zero derivative and does not enter (nx stays 3 ny).
    Ac_i, _, _ = continuous_model(a1, a2, g, incremental=True, d=d)
    np.testing.assert_array_equal(Ac_i, continuous_model(a1, a2, g, incremental=True)[0])


def test_continuous_model_invalid_shapes():
    with pytest.raises(ValueError, match=r"a1: expected a square"):
        continuous_model(np.zeros((2, 3)), np.zeros((2, 2)), np.zeros((2, 1)))
    with pytest.raises(ValueError, match=r"a2: expected \(2, 2\), got \(3, 3\)"):
        continuous_model(np.zeros((2, 2)), np.zeros((3, 3)), np.zeros((2, 1)))
    with pytest.raises(ValueError, match=r"g: expected \(2, n\), got \(3, 1\)"):
        continuous_model(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((3, 1)))
    with pytest.raises(ValueError, match=r"d: expected \(2,\), got \(3,\)"):
        continuous_model(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 1)), d=np.zeros(3))


# --------------------------------------------------------------------------- controller


class DoubleIntegrator:
    """ÿ = u/m per axis: drift 0, g = I/m (or a redundant 4th input), actuator = u."""

    def __init__(self, ny=3, m=1.0, redundant=False):
        self.ny, self.m = ny, m
        self.g = np.eye(ny) / m
        if redundant:  # a 4th input acting like the 1st and 2nd together
            self.g = np.hstack([self.g, (self.g[:, :1] + self.g[:, 1:2]) / 2])
        self.nu = self.g.shape[1]

    def drift(self, y, ydot):
        return np.zeros(self.ny)

    def input_matrix(self, y):
        return self.g

    def to_actuator(self, u, y):
        return self.g @ u * self.m  # generalized force on each axis


class ToyRobot:
    """Nonlinear 3-output / 4-input model: Coriolis-like quadratic drift, f(y, 0) = 0."""

    ny, nu = 3, 4

    def __init__(self):
        rng = np.random.default_rng(1)
        self.H = rng.normal(scale=0.5, size=(3, 3, 3))
        self.G = rng.uniform(0.1, 0.3, (3, 4)) * np.array([1.0, -1.0, 1.0, -1.0])

    def drift(self, y, v):
        return -np.einsum("ijk,j,k->i", self.H, v, v) * np.cos(y[2])

    def input_matrix(self, y):
        return self.G * (1.0 + 0.1 * np.sin(y[2]))

    def to_actuator(self, u, y):
        return u + np.array([1.0, 1.0, 0.0, 0.0])  # e.g. + gravity feed-forward


def closed_loop(variant, qu, steps=400, force=2.0, target=(0.01, -0.02, 0.005), **kw):
    """GPC + KalmanObserver on an exactly (ZOH) simulated double integrator with an
    unmodelled constant force; returns the position errors (steps, ny)."""
    model = DoubleIntegrator()
    ny = model.ny
    ctrl = GPCController(model, DT, variant=variant, input_weight=qu, **kw)
    Ac, Bc, _ = continuous_model(np.zeros((ny, ny)), np.zeros((ny, ny)), np.eye(ny))
    A, B = discretize(Ac, Bc, DT, method="zoh")
    obs = KalmanObserver(ny, DT)
    obs.reset(np.zeros(ny))
    x = np.zeros(2 * ny)
    w = np.tile(target, (ctrl.N, 1))
    errors = []
    for _ in range(steps):
        x_hat = obs.step(x[:ny])
        out = ctrl.step(x_hat, w)
        x = A @ x + B @ (out.actuator + force) / model.m
        errors.append(x[:ny] - target)
    return np.array(errors)


def test_incremental_gpc_is_offset_free_under_constant_force():
    # The paper's incremental setting: N = 10, Nu = 9, No = 1.
    err = closed_loop(
        "incremental", 1e-4, prediction_horizon=10, control_horizon=9, insensitivity_horizon=1
    )
    assert np.isfinite(err).all()
    assert np.abs(err[-50:]).max() < 1e-6


def test_absolute_gpc_keeps_an_offset_that_shrinks_with_qu():
    offsets = []
    for qu in (1e-2, 3e-3, 1e-3):
        err = closed_loop("absolute", qu, prediction_horizon=10)
        final = np.abs(err[-50:]).max(axis=0)
        # Settled (constant) but not zero.
        assert np.abs(err[-1] - err[-50]).max() < 1e-6
        assert final.min() > 1e-4
        offsets.append(final.max())
    assert offsets[0] > offsets[1] > offsets[2]


@pytest.mark.parametrize("variant", ["absolute", "incremental"])
@pytest.mark.parametrize("linearization", ["difference", "tangent"])
@pytest.mark.parametrize("discretization", ["series", "zoh"])
def test_controller_equals_the_functional_pipeline(variant, linearization, discretization):
    """The controller's fast path = continuous_model -> discretize -> prediction -> solve."""
    from gpcbench.control.linearize import difference_decomposition, tangent_linearization

    model = ToyRobot()
    N, No, Nu = 8, 1, 6
    ctrl = GPCController(
        model,
        DT,
        prediction_horizon=N,
        control_horizon=Nu,
        insensitivity_horizon=No,
        output_weight=[1.0, 2.0, 0.5],
        input_weight=1e-3,
        variant=variant,
        linearization=linearization,
        discretization=discretization,
    )
    rng = np.random.default_rng(21)
    inc = variant == "incremental"
    u_prev = rng.normal(size=4)
    ctrl.reset(u_prev)
    for _ in range(3):
        x_hat = rng.normal(scale=0.2, size=9)
        w_prev = rng.normal(scale=0.05, size=(N, 3))
        y, yd = x_hat[:3], x_hat[3:6]
        if linearization == "difference":
            a1, a2 = difference_decomposition(model.drift, y, yd)
            d = None
        else:
            a1, a2, d = tangent_linearization(model.drift, y, yd)
        Ac, Bc, C = continuous_model(a1, a2, model.input_matrix(y), incremental=inc, d=d)
        A, B = discretize(Ac, Bc, DT, method=discretization)
        F, G = prediction_matrices(A, B, C, N, No=No, Nu=Nu, incremental=inc)
        if inc:
            x = x_hat
        else:
            x = x_hat[:6] if d is None else np.r_[x_hat[:6], 1.0]
        U, cost = solve_square_root(F, G, x, w_prev[No:].ravel(), [1.0, 2.0, 0.5], 1e-3)

        out = ctrl.step(x_hat, w_prev)
        assert isinstance(out, GPCStep)
        first = U[:4]
        if inc:
            np.testing.assert_allclose(out.du, first, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(out.u, u_prev + DT * first, rtol=1e-9, atol=1e-9)
            u_prev = out.u
        else:
            assert out.du is None
            np.testing.assert_allclose(out.u, first, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(out.actuator, out.u + [1.0, 1.0, 0.0, 0.0], rtol=1e-12)
        assert out.cost == pytest.approx(cost, rel=1e-9)
        assert out.predicted.shape == (N - No, 3)
        np.testing.assert_allclose(out.predicted.ravel(), F @ x + G @ U, rtol=1e-9, atol=1e-12)
        assert set(out.stage_times) == {
            "composition",
            "linearization",
            "discretization",
            "prediction",
            "solve",
        }
        assert all(t >= 0.0 for t in out.stage_times.values())


@pytest.mark.parametrize("variant", ["absolute", "incremental"])
@pytest.mark.parametrize(("N", "No", "last"), [(12, 9, 12), (12, 4, 7), (5, 0, 1), (20, 17, 20)])
def test_solve_window_equals_the_functional_pipeline(variant, N, No, last):
    """solve(window=(N, No, last)): rows No+1..last of an N-step prediction, N moves."""
    from gpcbench.control.linearize import difference_decomposition

    model = ToyRobot()
    inc = variant == "incremental"
    ctrl = GPCController(model, DT, prediction_horizon=12, insensitivity_horizon=9,
                         output_weight=[1.0, 2.0, 0.5], input_weight=1e-3, variant=variant)
    rng = np.random.default_rng(N + No + last)
    for _ in range(2):  # the window's buffers are reused
        x_hat = rng.normal(scale=0.2, size=9)
        w = rng.normal(scale=0.05, size=(last - No, 3))
        y, yd = x_hat[:3], x_hat[3:6]
        a1, a2 = difference_decomposition(model.drift, y, yd)
        Ac, Bc, C = continuous_model(a1, a2, model.input_matrix(y), incremental=inc)
        A, B = discretize(Ac, Bc, DT)
        F, G = prediction_matrices(A, B, C, N, No=No, Nu=N, incremental=inc)
        rows = (last - No) * 3
        x = x_hat if inc else x_hat[:6]
        U, cost = solve_square_root(F[:rows], G[:rows], x, w.ravel(), [1.0, 2.0, 0.5], 1e-3)
        sol = ctrl.solve(x_hat, w, window=(N, No, last))
        assert sol.sequence.shape == (N, 4)
        np.testing.assert_allclose(sol.sequence.ravel(), U, rtol=1e-9, atol=1e-12)
        assert sol.cost == pytest.approx(cost, rel=1e-9)
        np.testing.assert_allclose(sol.predicted.ravel(), F[:rows] @ x + G[:rows] @ U,
                                   rtol=1e-9, atol=1e-12)
        assert set(sol.stage_times) == set(SOLVE_STAGES)
    # A flat reference is accepted too, and no input was applied.
    flat = ctrl.solve(x_hat, w.ravel(), window=(N, No, last))
    np.testing.assert_array_equal(flat.sequence, sol.sequence)
    np.testing.assert_array_equal(ctrl.u_prev, np.zeros(4))


def test_solve_default_window_is_the_step():
    ctrl = GPCController(ToyRobot(), DT, prediction_horizon=8, control_horizon=5,
                         insensitivity_horizon=1, input_weight=1e-3)
    x_hat, w = np.full(9, 0.05), np.full((8, 3), 0.01)
    sol = ctrl.solve(x_hat, w[1:])
    out = ctrl.step(x_hat, w)
    assert sol.sequence.shape == (5, 4)
    np.testing.assert_array_equal(sol.sequence[0], out.u)
    assert sol.cost == out.cost
    np.testing.assert_array_equal(sol.predicted, out.predicted)


def test_solve_keeps_a_few_windows_and_checks_them():
    ctrl = GPCController(DoubleIntegrator(), DT, prediction_horizon=10)
    for N in range(10, 2, -1):
        ctrl.solve(np.zeros(6), np.ones(6), window=(N, N - 2, N))
    assert len(ctrl._windows) <= 4
    with pytest.raises(ValueError, match=r"window last must be an integer in No\+1\.\.N"):
        ctrl.solve(np.zeros(6), np.ones(6), window=(10, 8, 11))
    with pytest.raises(ValueError, match=r"insensitivity_horizon No must be an integer in 0\.\.N-1"):
        ctrl.solve(np.zeros(6), np.ones(6), window=(10, 10, 10))
    with pytest.raises(DimensionError, match=r"w: expected \(6,\), got \(3,\)"):
        ctrl.solve(np.zeros(6), np.ones(3), window=(10, 8, 10))


def test_controller_from_rest_uses_kappa_and_stays_finite():
    ctrl = GPCController(ToyRobot(), DT, variant="incremental")
    out = ctrl.step(np.zeros(9), np.full((10, 3), 0.01))
    assert np.isfinite(out.u).all() and np.isfinite(out.cost)


def test_controller_rank_deficient_qu_zero_is_finite():
    model = DoubleIntegrator(redundant=True)
    ctrl = GPCController(model, DT, input_weight=0.0)
    out = ctrl.step(np.zeros(9), np.full((10, 3), 0.01))
    assert np.isfinite(out.u).all() and np.isfinite(out.cost)
    assert ctrl.fallback_count == 1


def test_controller_accepts_short_state_for_absolute():
    ctrl = GPCController(DoubleIntegrator(), DT)
    a = ctrl.step(np.zeros(6), np.ones((10, 3))).u
    ctrl.reset()
    b = ctrl.step(np.r_[np.zeros(6), 5.0, 5.0, 5.0], np.ones((10, 3))).u
    np.testing.assert_array_equal(a, b)


def test_controller_reset_sets_the_integrator():
    ctrl = GPCController(DoubleIntegrator(), DT, variant="incremental")
    ctrl.reset([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(ctrl.u_prev, [1.0, 2.0, 3.0])
    out = ctrl.step(np.zeros(9), np.zeros((10, 3)))
    np.testing.assert_allclose(out.u, [1.0, 2.0, 3.0] + DT * out.du)
    with pytest.raises(ValueError, match=r"u0: expected \(3,\), got \(2,\)"):
        ctrl.reset([1.0, 2.0])


def test_models_satisfy_the_protocol():
    assert isinstance(DoubleIntegrator(), ControllerModel)
    assert isinstance(ToyRobot(), ControllerModel)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": 0.0}, r"dt must be a finite number > 0"),
        ({"prediction_horizon": 0}, r"prediction_horizon N must be an integer >= 1, got 0"),
        ({"control_horizon": 11}, r"control_horizon Nu must be an integer in 1..N \(N = 10\)"),
        ({"control_horizon": 0}, r"control_horizon Nu must be an integer in 1..N"),
        ({"insensitivity_horizon": 10}, r"insensitivity_horizon No must be an integer in 0..N-1"),
        ({"output_weight": -1.0}, r"output_weight must be finite and >= 0"),
        ({"input_weight": [1.0, -1.0, 1.0]}, r"input_weight must be finite and >= 0"),
        (
            {"input_weight": [1.0, 1.0]},
            r"input_weight: expected a scalar or \(nu,\) = \(3,\), got \(2,\)",
        ),
        (
            {"output_weight": [1.0, 1.0, 1.0, 1.0]},
            r"output_weight: expected a scalar or \(ny,\) = \(3,\)",
        ),
        ({"variant": "relative"}, r"variant must be one of 'absolute', 'incremental'"),
        ({"linearization": "exact"}, r"linearization must be one of 'difference', 'tangent'"),
        ({"discretization": "euler"}, r"discretization must be one of 'series', 'zoh'"),
        ({"series_order": 0}, r"series_order must be an integer >= 1"),
        ({"kappa": 0.0}, r"kappa must be a finite number > 0"),
    ],
)
def test_controller_invalid_arguments(kwargs, match):
    args = {"dt": DT} | kwargs
    with pytest.raises(ValueError, match=match):
        GPCController(DoubleIntegrator(), **args)


def test_controller_invalid_model_and_step_arguments():
    with pytest.raises(ValueError, match=r"model: expected a ControllerModel with a method drift"):
        GPCController(object(), DT)
    ctrl = GPCController(DoubleIntegrator(), DT, variant="incremental")
    with pytest.raises(ValueError, match=r"x_hat: expected \(9,\), got \(6,\)"):
        ctrl.step(np.zeros(6), np.zeros((10, 3)))
    with pytest.raises(ValueError, match=r"w_preview: expected \(10, 3\), got \(9, 3\)"):
        ctrl.step(np.zeros(9), np.zeros((9, 3)))
    with pytest.raises(ValueError, match=r"x_hat must be finite"):
        ctrl.step(np.full(9, np.nan), np.zeros((10, 3)))
    absolute = GPCController(DoubleIntegrator(), DT)
    with pytest.raises(ValueError, match=r"x_hat: expected \(9,\) or \(6,\), got \(5,\)"):
        absolute.step(np.zeros(5), np.zeros((10, 3)))


def test_step_time_is_reported():
    """Not a timed assertion: prints the median step time (3 outputs, 4 inputs, N = 10)."""
    ctrl = GPCController(
        ToyRobot(), DT, variant="incremental", control_horizon=9, insensitivity_horizon=1
    )
    rng = np.random.default_rng(0)
    x_hat, w = rng.normal(scale=0.1, size=9), np.full((10, 3), 0.01)
    times = []
    for _ in range(300):
        t0 = time.perf_counter()
        ctrl.step(x_hat, w)
        times.append(time.perf_counter() - t0)
    print(f"\nGPCController.step median {np.median(times[50:]) * 1e6:.1f} us (N=10, 3 out, 4 in)")
