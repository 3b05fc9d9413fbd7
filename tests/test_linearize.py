"""Exact linearization by differences (paper eqs. 4-12) and tangent linearization."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gpcbench.control.linearize import difference_decomposition, tangent_linearization

# --------------------------------------------------------------------------- helpers


def make_drift(H0, H1, L, P, T):
    """A random nonlinear drift with f(y, 0) = 0 for every y.

    Quadratic forms in ẏ with y-dependent coefficients, sin(y)·ẏ terms, triple
    products and a non-polynomial tanh(ẏ) term.
    """

    def f(y, v):
        H = H0 + H1 * np.sin(y)[None, None, :]
        quad = np.einsum("ijk,j,k->i", H, v, v)
        lin = (L * np.sin(y + 0.3)[None, :]) @ v
        prod = P * v * np.roll(v, 1) * np.cos(y)
        smooth = T @ np.tanh(v) * np.exp(-(y @ y))
        return quad + lin + prod + smooth

    return f


def residual_ok(a1, a2, y, v, target, rtol=1e-12):
    """a1 y + a2 ẏ == target to rounding, relative to the size of the terms."""
    lhs = a1 @ y + a2 @ v
    scale = 1.0 + np.abs(a1) @ np.abs(y) + np.abs(a2) @ np.abs(v) + np.abs(target)
    return np.all(np.abs(lhs - target) <= rtol * scale), np.max(np.abs(lhs - target) / scale)


coef = st.floats(-5, 5, allow_nan=False, allow_infinity=False)
# States: ordinary values, exact zeros and values below kappa.
component = st.one_of(
    st.floats(-3, 3, allow_nan=False, allow_infinity=False),
    st.just(0.0),
    st.sampled_from([1e-300, -1e-12, 3e-9, -5e-7]),
)


@st.composite
def problems(draw):
    n = draw(st.integers(1, 4))
    H0 = draw(arrays(float, (n, n, n), elements=coef))
    H1 = draw(arrays(float, (n, n, n), elements=coef))
    L = draw(arrays(float, (n, n), elements=coef))
    P = draw(arrays(float, (n,), elements=coef))
    T = draw(arrays(float, (n, n), elements=coef))
    y = draw(arrays(float, (n,), elements=component))
    v = draw(arrays(float, (n,), elements=component))
    return make_drift(H0, H1, L, P, T), y, v


# --------------------------------------------------------------------------- difference


@settings(max_examples=300, deadline=None)
@given(problems())
def test_difference_decomposition_is_exact(problem):
    f, y, v = problem
    a1, a2 = difference_decomposition(f, y, v)
    assert a1.shape == a2.shape == (y.size, y.size)
    assert np.isfinite(a1).all() and np.isfinite(a2).all()
    # f(y, 0) = 0 -> the position columns vanish (eqs. 11-12).
    assert np.all(a1 == 0.0)
    ok, err = residual_ok(a1, a2, y, v, f(y, v))
    assert ok, f"relative residual {err:.3e}"


def test_columns_are_the_papers_divided_differences():
    """Column j of a2 = [f(y, 0_{<j}, v_j, v_{>j}) - f(y, 0_{<=j}, v_{>j})] / v_j (eq. 10)."""
    rng = np.random.default_rng(3)
    f = make_drift(*(rng.normal(size=s) for s in [(3, 3, 3), (3, 3, 3), (3, 3), (3,), (3, 3)]))
    y, v = np.array([0.2, -0.4, 0.1]), np.array([0.7, -1.1, 0.4])
    _, a2 = difference_decomposition(f, y, v)
    for j in range(3):
        hi, lo = v.copy(), v.copy()
        hi[:j] = 0.0
        lo[: j + 1] = 0.0
        np.testing.assert_allclose(a2[:, j], (f(y, hi) - f(y, lo)) / v[j], rtol=1e-13)


def sliding_star_drift(y, v, a=0.3, b=0.3, m_p=3.0, i_p=0.12, m_d=6.5):
    """f = -M⁻¹ m_d Jᵀ J̇ẏ of the proposed 4-PRP robot (reference/plant.md §9)."""
    x, z, psi = y
    t, s2 = np.tan(psi), 1.0 / np.cos(psi) ** 2
    J = np.array(
        [
            [-t, 1.0, -(a + x) * s2],
            [-t, 1.0, (a - x) * s2],
            [1.0, t, -(b - z) * s2],
            [1.0, t, (b + z) * s2],
        ]
    )
    xd, zd, pd = v
    h = np.array(
        [
            -2 * xd * pd * s2 - 2 * (a + x) * s2 * t * pd**2,
            -2 * xd * pd * s2 + 2 * (a - x) * s2 * t * pd**2,
            2 * zd * pd * s2 - 2 * (b - z) * s2 * t * pd**2,
            2 * zd * pd * s2 + 2 * (b + z) * s2 * t * pd**2,
        ]
    )
    M = np.diag([m_p, m_p, i_p]) + m_d * J.T @ J
    return -np.linalg.solve(M, m_d * J.T @ h)


@pytest.mark.parametrize(
    "v", [[0.1, -0.2, 1.5], [0.0, 0.3, -0.8], [0.2, 0.1, 0.0], [0.0, 0.0, 0.0], [1e-10, 0, 2.0]]
)
def test_exact_on_the_robot_drift(v):
    y, v = np.array([0.03, -0.05, 0.08]), np.array(v)
    a1, a2 = difference_decomposition(sliding_star_drift, y, v)
    assert np.all(a1 == 0.0)
    ok, err = residual_ok(a1, a2, y, v, sliding_star_drift(y, v), rtol=1e-13)
    assert ok, err


def test_zero_components_use_kappa_and_approximate_the_jacobian():
    """At ẏ = 0 every column is a one-sided difference with step kappa: ≈ ∂f/∂ẏ, no NaN."""

    def f(y, v):
        return np.array([np.sin(y[0]) * v[0] + 2.0 * v[1], y[1] * v[0] + v[1] ** 2])

    y, v = np.array([0.4, -1.2]), np.zeros(2)
    a1, a2 = difference_decomposition(f, y, v, kappa=1e-8)
    assert np.isfinite(a2).all() and np.all(a1 == 0.0)
    jac = np.array([[np.sin(0.4), 2.0], [-1.2, 0.0]])
    np.testing.assert_allclose(a2, jac, atol=1e-7)
    np.testing.assert_array_equal(a1 @ y + a2 @ v, f(y, v))  # exact: both sides are 0


@pytest.mark.parametrize("tiny", [1e-300, -1e-300, 5e-324, 1e-12, -9.9e-9])
def test_components_below_kappa_stay_finite(tiny):
    def f(y, v):
        return np.array([np.cos(y[0]) * v[0] * v[1] + v[0], v[0] ** 2 + 3 * v[1]])

    y, v = np.array([0.3, 0.2]), np.array([tiny, 0.8])
    a1, a2 = difference_decomposition(f, y, v)
    assert np.isfinite(a2).all()
    # Error bound 0.5·kappa·|v_j|·|f''| is far below rounding here.
    np.testing.assert_allclose(a1 @ y + a2 @ v, f(y, v), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(a2[:, 0], [np.cos(0.3) * 0.8 + 1.0, 0.0], atol=1e-7)


def test_general_drift_identity_relative_to_f00():
    """With f(y, 0) != 0 the a1 columns are computed: a1 y + a2 ẏ = f(y, ẏ) - f(0, 0)."""

    def f(y, v):
        return np.array([np.sin(y[0]) * np.cos(y[1]) + v[0] * y[1] + 0.7, y[0] * y[1] + v[1] ** 2])

    y, v = np.array([0.5, -0.9]), np.array([1.2, 0.0])
    a1, a2 = difference_decomposition(f, y, v)
    assert np.any(a1 != 0.0)
    target = f(y, v) - f(np.zeros(2), np.zeros(2))
    ok, err = residual_ok(a1, a2, y, v, target, rtol=1e-14)
    assert ok, err


def test_zero_position_component_in_general_drift():
    def f(y, v):
        return np.array([np.sin(y[0]) + y[1] ** 2 + v[0], np.exp(y[1]) - 1.0 + v[1] * y[0]])

    y, v = np.array([0.0, 0.6]), np.array([0.3, -0.2])
    a1, a2 = difference_decomposition(f, y, v)
    assert np.isfinite(a1).all()
    np.testing.assert_allclose(a1[:, 0], [1.0, 0.0], atol=1e-7)  # ∂f/∂y0 at (0, 0.6), v = 0
    ok, err = residual_ok(a1, a2, y, v, f(y, v))
    assert ok, err


def test_non_square_output():
    def f(y, v):
        return np.array([v[0] * v[1], np.sin(y[0]) * v[1], v[0] ** 3, 0.0])

    a1, a2 = difference_decomposition(f, [0.1, 0.2], [0.3, 0.4])
    assert a1.shape == a2.shape == (4, 2)


def test_does_not_modify_inputs():
    y, v = np.array([0.1, 0.2]), np.array([0.0, 0.4])
    y0, v0 = y.copy(), v.copy()
    difference_decomposition(lambda y, v: v * v, y, v)
    np.testing.assert_array_equal(y, y0)
    np.testing.assert_array_equal(v, v0)


def test_drift_returning_a_reused_buffer():
    buf = np.empty(2)

    def f(y, v):
        np.multiply(v, v, out=buf)
        return buf

    v = np.array([0.5, -0.3])
    a1, a2 = difference_decomposition(f, np.zeros(2), v)
    np.testing.assert_allclose(a2 @ v, v * v, rtol=1e-15)


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        (([0.0, 0.0, 0.0], [0.0, 0.0]), {}, r"ydot: expected \(3,\), got \(2,\)"),
        (([[0.0, 0.0]], [0.0, 0.0]), {}, r"y: expected \(n,\), got \(1, 2\)"),
        (([], []), {}, r"y: expected \(n,\) with n >= 1"),
        (([0.0, np.nan], [0.0, 0.0]), {}, r"y must be finite"),
        (([0.0, 0.0], [0.0, 0.0]), {"kappa": 0.0}, r"kappa must be a finite number > 0"),
        (([0.0, 0.0], [0.0, 0.0]), {"kappa": -1e-8}, r"kappa must be a finite number > 0"),
    ],
)
def test_invalid_arguments(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        difference_decomposition(lambda y, v: v, *args, **kwargs)


def test_invalid_drift_results():
    with pytest.raises(ValueError, match=r"f\(y, ydot\): expected a result of shape \(2,\)"):
        calls = iter([np.zeros(2), np.zeros(3)])
        difference_decomposition(lambda y, v: next(calls), [0.0, 0.0], [1.0, 1.0])
    with pytest.raises(ValueError, match=r"f\(y, ydot\): expected a result of shape \(m,\)"):
        difference_decomposition(lambda y, v: np.zeros((2, 2)), [0.0, 0.0], [1.0, 1.0])
    with pytest.raises(ValueError, match=r"non-finite"):
        difference_decomposition(lambda y, v: v * np.inf, [0.0, 0.0], [1.0, 1.0])
    with pytest.raises(ValueError, match=r"non-finite"):
        tangent_linearization(lambda y, v: y + np.nan, [0.0, 0.0], [1.0, 1.0])


# --------------------------------------------------------------------------- tangent


def known_drift(y, v):
    return np.array(
        [np.sin(y[0]) * v[1] + v[0] ** 2, y[1] * v[0] * v[2], np.cos(y[2]) * v[2] + y[0] * y[1]]
    )


def known_jacobians(y, v):
    a1 = np.array(
        [
            [np.cos(y[0]) * v[1], 0.0, 0.0],
            [0.0, v[0] * v[2], 0.0],
            [y[1], y[0], -np.sin(y[2]) * v[2]],
        ]
    )
    a2 = np.array(
        [
            [2 * v[0], np.sin(y[0]), 0.0],
            [y[1] * v[2], 0.0, y[1] * v[0]],
            [0.0, 0.0, np.cos(y[2])],
        ]
    )
    return a1, a2


@pytest.mark.parametrize(
    ("y", "v"),
    [
        ([0.3, -1.2, 0.7], [0.5, 2.0, -0.4]),
        ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
        ([5, 1, 2], [9, 0, 1]),
    ],
)
def test_tangent_linearization_matches_analytic_jacobian(y, v):
    y, v = np.array(y, float), np.array(v, float)
    a1, a2, d = tangent_linearization(known_drift, y, v)
    j1, j2 = known_jacobians(y, v)
    np.testing.assert_allclose(a1, j1, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(a2, j2, rtol=1e-8, atol=1e-8)
    # The affine remainder makes the model exact at the point.
    np.testing.assert_allclose(a1 @ y + a2 @ v + d, known_drift(y, v), rtol=1e-14, atol=1e-14)


def test_tangent_of_a_linear_drift_has_no_remainder():
    K1, K2 = np.array([[1.0, 2.0], [0.5, -1.0]]), np.array([[-3.0, 0.2], [0.1, -4.0]])
    y, v = np.array([0.3, 0.4]), np.array([-1.0, 2.0])
    a1, a2, d = tangent_linearization(lambda y, v: K1 @ y + K2 @ v, y, v)
    np.testing.assert_allclose(a1, K1, atol=1e-9)
    np.testing.assert_allclose(a2, K2, atol=1e-9)
    np.testing.assert_allclose(d, 0.0, atol=1e-9)


def test_tangent_invalid_arguments():
    with pytest.raises(ValueError, match=r"eps must be a finite number > 0"):
        tangent_linearization(known_drift, np.zeros(3), np.zeros(3), eps=0.0)
    with pytest.raises(ValueError, match=r"ydot: expected \(3,\), got \(4,\)"):
        tangent_linearization(known_drift, np.zeros(3), np.zeros(4))
