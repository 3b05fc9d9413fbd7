"""Discretization: truncated series (paper eq. 15) against the exact ZOH."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from gpcbench.control.discretize import DEFAULT_SERIES_ORDER, discretize

DT = 0.02


def robot_like(rng, incremental=False, nu=4):
    """Ac = [[0, I], [a1, a2]] (or the incremental form), |a2_ij| <= 10 1/s, g ~ 0.1-0.3."""
    a1 = rng.uniform(-1.0, 1.0, (3, 3))
    a2 = rng.uniform(-10.0, 10.0, (3, 3))
    g = rng.uniform(0.1, 0.3, (3, nu)) * rng.choice([-1.0, 1.0], (3, nu))
    z, eye = np.zeros((3, 3)), np.eye(3)
    if incremental:
        Ac = np.block([[z, eye, z], [z, z, eye], [z, a1, a2]])
        Bc = np.vstack([np.zeros((6, nu)), g])
    else:
        Ac = np.block([[z, eye], [a1, a2]])
        Bc = np.vstack([np.zeros((3, nu)), g])
    return Ac, Bc


def rel_error(A, B, Az, Bz):
    """Max abs difference relative to the largest entry, worst of A and B."""
    return max(np.abs(A - Az).max() / np.abs(Az).max(), np.abs(B - Bz).max() / np.abs(Bz).max())


def test_series_converges_to_zoh_and_meets_1e12_at_default_order():
    rng = np.random.default_rng(20261213)
    models = [robot_like(rng, inc) for inc in (False, True) for _ in range(40)]
    exact = [discretize(Ac, Bc, DT, method="zoh") for Ac, Bc in models]
    orders = range(1, 16)
    worst = {}
    for K in orders:
        worst[K] = max(
            rel_error(*discretize(Ac, Bc, DT, "series", K), Az, Bz)
            for (Ac, Bc), (Az, Bz) in zip(models, exact, strict=True)
        )
    print("\nseries order K: worst relative error vs ZOH (dt = 0.02 s, |a2| <= 10 1/s)")
    for K in orders:
        mark = "  <- default" if K == DEFAULT_SERIES_ORDER else ""
        print(f"  K = {K:2d}: {worst[K]:.2e}{mark}")
    # Decreasing until the rounding floor, then stays there.
    for K in range(1, 12):
        assert worst[K + 1] < worst[K]
    assert worst[DEFAULT_SERIES_ORDER] < 1e-12
    assert worst[15] < 1e-14


def test_series_is_the_truncated_sum_of_eq_15():
    """A = Σ_{k=0}^{K} (Ac δ)^k/k!, B = Σ_{k=1}^{K} Ac^{k-1} δ^k/k! Bc, term by term."""
    rng = np.random.default_rng(1)
    Ac, Bc = rng.normal(size=(5, 5)), rng.normal(size=(5, 2))
    for K in (1, 2, 3, 7):
        A_ref = sum(np.linalg.matrix_power(Ac * DT, k) / math.factorial(k) for k in range(K + 1))
        B_ref = sum(
            np.linalg.matrix_power(Ac, k - 1) @ Bc * DT**k / math.factorial(k)
            for k in range(1, K + 1)
        )
        A, B = discretize(Ac, Bc, DT, order=K)
        np.testing.assert_allclose(A, A_ref, rtol=1e-14, atol=1e-16)
        np.testing.assert_allclose(B, B_ref, rtol=1e-14, atol=1e-18)


def test_double_integrator_is_exact_for_order_2():
    Ac = np.array([[0.0, 1.0], [0.0, 0.0]])
    Bc = np.array([[0.0], [1.0]])
    for method, order in (("series", 2), ("series", 12), ("zoh", 1)):
        A, B = discretize(Ac, Bc, 0.1, method=method, order=order)
        np.testing.assert_allclose(A, [[1.0, 0.1], [0.0, 1.0]], rtol=1e-15)
        np.testing.assert_allclose(B, [[0.005], [0.1]], rtol=1e-14)


def test_zoh_matches_python_control():
    rng = np.random.default_rng(5)
    Ac, Bc = robot_like(rng)
    A, B = discretize(Ac, Bc, DT, method="zoh")
    sysd = control.c2d(control.ss(Ac, Bc, np.eye(6), 0), DT, method="zoh")
    np.testing.assert_allclose(A, sysd.A, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(B, sysd.B, rtol=1e-12, atol=1e-15)


def test_zoh_step_invariance_against_integration():
    """The ZOH model reproduces the continuous response at the sample instants."""
    from scipy.integrate import solve_ivp

    rng = np.random.default_rng(8)
    Ac, Bc = robot_like(rng, nu=2)
    x0, u = rng.normal(size=6), rng.normal(size=2)
    A, B = discretize(Ac, Bc, DT, method="zoh")
    sol = solve_ivp(lambda t, x: Ac @ x + Bc @ u, (0.0, DT), x0, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(A @ x0 + B @ u, sol.y[:, -1], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((np.zeros((2, 3)), np.zeros((2, 1)), DT), {}, r"Ac: expected a square"),
        (
            (np.zeros((2, 2)), np.zeros((3, 1)), DT),
            {},
            r"Bc: expected \(2, n\), got \(3, 1\)",
        ),
        ((np.zeros((2, 2)), np.zeros(2), DT), {}, r"Bc: expected \(2, n\), got \(2,\)"),
        ((np.zeros((2, 2)), np.zeros((2, 1)), 0.0), {}, r"dt must be a finite number > 0"),
        ((np.zeros((2, 2)), np.zeros((2, 1)), -0.02), {}, r"dt must be a finite number > 0"),
        ((np.zeros((2, 2)), np.zeros((2, 1)), np.inf), {}, r"dt must be a finite number > 0"),
        ((np.zeros((2, 2)), np.zeros((2, 1)), DT), {"method": "tustin"}, r"method must be one of"),
        ((np.zeros((2, 2)), np.zeros((2, 1)), DT), {"order": 0}, r"order must be an integer >= 1"),
        ((np.zeros((2, 2)), np.zeros((2, 1)), DT), {"order": 2.5}, r"order must be an integer"),
        ((np.full((2, 2), np.nan), np.zeros((2, 1)), DT), {}, r"Ac must be finite"),
    ],
)
def test_invalid_arguments(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        discretize(*args, **kwargs)


@pytest.mark.parametrize("order", [1, 2, 5, DEFAULT_SERIES_ORDER, 16])
def test_reused_series_and_predictor_equal_fresh_ones_bit_for_bit(order):
    """The views made once at construction give, call after call, what fresh buffers give."""
    from gpcbench.control.discretize import SeriesEvaluator
    from gpcbench.control.predict import Predictor

    rng = np.random.default_rng(order)
    series = SeriesEvaluator(9, 4, order)
    horizons = {N: (min(1, N - 1), max(N - 1, 1)) for N in (1, 2, 7, 10)}  # N: (No, Nu)
    predictors = {N: Predictor(N, No, Nu, True, 9, 3, 4) for N, (No, Nu) in horizons.items()}
    C = np.hstack([np.eye(3), np.zeros((3, 6))])
    for _ in range(3):
        Ac, Bc = robot_like(rng, incremental=True)
        aug = np.zeros((13, 13))
        aug[:9, :9], aug[:9, 9:] = Ac, Bc
        A, B = series.run(aug, DT)
        A_fresh, B_fresh = SeriesEvaluator(9, 4, order).run(aug, DT)
        np.testing.assert_array_equal(A, A_fresh)
        np.testing.assert_array_equal(B, B_fresh)
        for N, pred in predictors.items():
            F, G = pred.build(A, B, C)
            No, Nu = horizons[N]
            F_fresh, G_fresh = Predictor(N, No, Nu, True, 9, 3, 4).build(A.copy(), B.copy(), C)
            np.testing.assert_array_equal(F, F_fresh)
            np.testing.assert_array_equal(G, G_fresh)
            powers = [C @ np.linalg.matrix_power(A, k) for k in range(No + 1, N + 1)]
            np.testing.assert_allclose(F, np.vstack(powers), rtol=1e-12, atol=1e-15)
            assert G.shape == ((N - No) * 3, Nu * 4)
