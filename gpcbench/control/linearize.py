"""Exact linearization by differences and tangent linearization of ÿ = f(y, ẏ).

The paper's "exact linearization" (eqs. 4-12) writes the nonlinear drift of the
equations of motion ÿ = f(y, ẏ) + g(y) u (eq. 1) as

    f(y, ẏ) = a1(y, ẏ) y + a2(y, ẏ) ẏ,

where every column of a1 and a2 is a divided difference taken along a fixed
coordinate order so that the sum telescopes. This is a state-dependent
coefficient (SDC) factorization: exact at the current state, not a tangent
approximation. :func:`tangent_linearization` gives the ordinary Jacobian
linearization with an affine remainder, for comparison.

Both are evaluated along one telescoping path of points that is known in advance, so a model
may evaluate the whole path in one batched call (``drift_batch``, e.g.
:meth:`gpcbench.control.model.RobotModel.drift_batch`, which factors M(y) once); a model
without one gets a loop over its scalar drift (:func:`batch_of`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_real, format_shape
from gpcbench.errors import DimensionError

__all__ = [
    "batch_of",
    "difference_coefficients",
    "difference_decomposition",
    "divided_differences",
    "evaluator",
    "tangent_linearization",
]

Array = NDArray[np.float64]
#: ``f(y, ydot) -> (m,)``: the drift of ÿ = f(y, ẏ) + g(y) u.
Drift = Callable[[Array, Array], ArrayLike]
#: ``f(y, ydot)`` checked to return a float (m,) array (see :func:`evaluator`).
Evaluator = Callable[[Array, Array], Array]
#: ``fb(y, V) -> (k, m)``: the drift at every row of V (k, n) for one position y.
BatchDrift = Callable[[Array, Array], ArrayLike]


def _check_state(y: ArrayLike, ydot: ArrayLike) -> tuple[Array, Array]:
    y_arr = check_array("y", y, (None,))
    ydot_arr = check_array("ydot", ydot, (y_arr.shape[0],))
    if y_arr.shape[0] < 1:
        raise DimensionError("y: expected (n,) with n >= 1, got (0,)")
    return y_arr, ydot_arr


def evaluator(f: Drift, m: int | None, finite: bool = True) -> Evaluator:
    """Wrap a drift so that it returns a fresh float (m,) array.

    Parameters
    ----------
    f : callable
        ``f(y, ydot) -> (m,)`` array_like.
    m : int or None
        Expected result length; None takes it from the first call.
    finite : bool, optional
        Check every result for NaN/inf (default True). The controller passes False and
        checks its final cost instead.

    Returns
    -------
    callable
        ``fe(y, ydot) -> (m,) ndarray``, a copy (a model that returns one reused buffer
        must not alias earlier results).

    Raises
    ------
    DimensionError
        (when called) ``"f(y, ydot): expected a result of shape (3,), got (2,)"``.
    ValueError
        (when called, with `finite`) for a non-finite result.

    Examples
    --------
    >>> fe = evaluator(lambda y, v: [v[0] ** 2], 1)
    >>> fe(np.zeros(1), np.array([3.0]))
    array([9.])
    """
    expected = [m]

    def call(y: Array, ydot: Array) -> Array:
        out = np.array(f(y, ydot), dtype=float)
        if out.ndim != 1 or (expected[0] is not None and out.shape[0] != expected[0]):
            want = "(m,)" if expected[0] is None else f"({expected[0]},)"
            raise DimensionError(
                f"f(y, ydot): expected a result of shape {want}, got {format_shape(out.shape)}"
            )
        if finite and not np.isfinite(out).all():
            raise ValueError(f"f(y, ydot) returned non-finite values {out} at y={y}, ydot={ydot}")
        expected[0] = out.shape[0]
        return out

    return call


def batch_of(fe: Evaluator) -> BatchDrift:
    """Batched drift from a scalar one, for a model without ``drift_batch``.

    Parameters
    ----------
    fe : callable
        ``fe(y, ydot) -> (m,) ndarray`` (e.g. from :func:`evaluator`).

    Returns
    -------
    callable
        ``fb(y, V) -> (k, m) ndarray`` with row i equal to ``fe(y, V[i])``.

    Examples
    --------
    >>> fb = batch_of(lambda y, v: v * v)
    >>> fb(np.zeros(2), np.array([[1.0, 2.0], [3.0, 0.0]])).tolist()
    [[1.0, 4.0], [9.0, 0.0]]
    """

    def fb(y: Array, V: Array) -> Array:
        return np.array([fe(y, v) for v in V])

    return fb


@functools.lru_cache(maxsize=8)
def _staircase(n: int) -> Array:
    """(n+1, n) read-only: row i is ones from column i on (the path P_{i-1} = staircase[i] * v)."""
    mask: Array = np.triu(np.ones((n + 1, n)))
    mask.setflags(write=False)
    return mask


def divided_differences(vals: Array, v: Array) -> Array:
    """Columns ``(vals[j] - vals[j+1]) / v[j]`` of a function's values along a telescoping path.

    Parameters
    ----------
    vals : (n+1, m) ndarray
        The function at ``P_{-1} = v, P_0, ..., P_{n-1} = 0`` (``P_j``: v with components 0..j zeroed).
    v : (n,) ndarray
        The path's components, none zero.

    Returns
    -------
    (m, n) ndarray
        Column j is the divided difference along component j (eq. 8). The compiled
        linearization (:mod:`~gpcbench.control.sample_kernel`) runs this same function.

    Examples
    --------
    >>> divided_differences(np.array([[4.0], [1.0], [0.0]]), np.array([2.0, 1.0])).tolist()
    [[1.5, 1.0]]
    """
    return (vals[:-1] - vals[1:]).T / v


def _telescope(
    evaluate: Callable[[Array], ArrayLike],
    v: Array,
    kappa: float,
    name: str,
    f_start: Array | None = None,
) -> tuple[Array, Array]:
    """Divided differences of a function along v -> 0, one coordinate at a time.

    ``evaluate(P)`` returns the function at every row of the points P (k, n) as (k, m).
    Column j is ``[fx(P_{j-1}) - fx(P_j)] / v_j`` where ``P_j`` is v with its components
    0..j set to zero (``P_{-1} = v``). Components with ``|v_j| < kappa`` use the step
    ``s_j = ±kappa`` instead: ``[fx(P_j + s_j e_j) - fx(P_j)] / s_j``. Every point is
    known in advance, so they are evaluated in one call: ``P_{-1}`` (unless `f_start`
    already holds ``fx(v)``), the ``P_j`` whose component j is non-zero (a zero component
    leaves the point unchanged and reuses the previous value), then the zero-rule points.

    Returns the (m, n) columns and ``fx(P_{n-1})`` (= fx(0)).
    """
    n = v.shape[0]
    vl = v.tolist()  # scalar logic on Python floats: cheaper than numpy at n = 3
    if f_start is None and min(map(abs, vl)) >= kappa:
        # No zero or tiny component (the common case): the points are the path itself,
        # P_{-1} = v, ..., P_{n-1} = 0, in one product with the staircase of ones (a zeroed
        # negative component is -0.0, which no drift tells from 0.0 but by the sign of a zero).
        vals = np.asarray(evaluate(_staircase(n) * v), dtype=float)
        if vals.ndim != 2 or vals.shape[0] != n + 1:
            raise DimensionError(
                f"{name}: expected a result of shape ({n + 1}, m), got {format_shape(vals.shape)}"
            )
        return divided_differences(vals, v), vals[n]
    tiny = [j for j in range(n) if abs(vl[j]) < kappa]
    # The points as Python lists (a handful of floats: cheaper than numpy row writes).
    rows = [vl] if f_start is None else []
    point = list(vl)
    for j in range(n):
        point[j] = 0.0
        if vl[j] != 0.0:
            rows.append(list(point))
    step_list = list(vl)
    for j in tiny:
        step_list[j] = -kappa if vl[j] < 0.0 else kappa
        point = [0.0] * (j + 1) + vl[j + 1 :]
        point[j] = step_list[j]
        rows.append(point)
    steps = np.array(step_list) if tiny else v
    k = len(rows)
    res = np.asarray(evaluate(np.array(rows)), dtype=float)
    if res.ndim != 2 or res.shape[0] != k:
        raise DimensionError(
            f"{name}: expected a result of shape ({k}, m), got {format_shape(res.shape)}"
        )
    m = res.shape[1]
    vals = np.empty((n + 1, m))
    if f_start is None:
        vals[0] = res[0]
        row = 1
    else:
        vals[0] = f_start
        row = 0
    for j in range(n):
        if vl[j] != 0.0:
            vals[j + 1] = res[row]
            row += 1
        else:
            vals[j + 1] = vals[j]
    numer = vals[:-1] - vals[1:]
    for j in tiny:
        numer[j] = res[row] - vals[j + 1]
        row += 1
    cols = np.empty((m, n))
    np.divide(numer.T, steps, out=cols)
    return cols, vals[n]


def difference_coefficients(
    fb: BatchDrift, fe: Evaluator, y: Array, ydot: Array, kappa: float
) -> tuple[Array, Array]:
    """Compute a1, a2 of :func:`difference_decomposition` without argument checks.

    Parameters
    ----------
    fb : callable
        ``fb(y, V) -> (k, m)``: f(y, V[i]) for every row of V (k, n), the model's
        ``drift_batch`` or :func:`batch_of` its scalar drift. The velocity path (eq. 8) is
        one call of `fb`.
    fe : callable
        ``fe(y, ydot) -> (m,) ndarray`` (:func:`evaluator`), for the position part, only
        needed when f(y, 0) != 0: differences of f(., 0) against y_r = 0 (eq. 10). Zero
        numerators (eq. 12) give a1 = 0 without evaluating it.
    y, ydot : (n,) ndarray
        Positions and velocities (checked by the caller).
    kappa : float > 0
        κ of the zero rule.

    Returns
    -------
    a1, a2 : (m, n) ndarray
        As :func:`difference_decomposition`, which is this function on checked arguments.

    Examples
    --------
    >>> fe = evaluator(lambda y, v: v * v, 2)
    >>> a1, a2 = difference_coefficients(batch_of(fe), fe, np.zeros(2), np.array([1.0, 3.0]), 1e-8)
    >>> a2.tolist()
    [[1.0, 0.0], [0.0, 3.0]]
    """
    a2, f_rest = _telescope(lambda V: fb(y, V), ydot, kappa, "drift_batch(y, V)")
    if any(f_rest.tolist()):  # (list: cheaper than ndarray.any() for a few values)
        zero_v = np.zeros(y.shape[0])
        a1, _ = _telescope(
            lambda Q: np.array([fe(q, zero_v) for q in Q]), y, kappa, "f(y, 0)", f_rest
        )
    else:
        a1 = np.zeros(a2.shape)
    return a1, a2


def difference_decomposition(
    f: Drift,
    y: ArrayLike,
    ydot: ArrayLike,
    kappa: float = 1e-8,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact linearization of f(y, ẏ) by telescoping divided differences.

    Parameters
    ----------
    f : callable
        Drift ``f(y, ydot) -> (m,)`` of ÿ = f(y, ẏ) + g(y) u [m/s² or rad/s²].
        It must not modify its arguments and must not keep references to
        them: the arrays passed are work arrays that change between calls.
    y : (n,) array_like
        Positions x1 = y [m, rad].
    ydot : (n,) array_like
        Velocities x2 = ẏ [m/s, rad/s].
    kappa : float > 0, optional
        Substitute for zero state components, paper's κ → 0 (default 1e-8).

    Returns
    -------
    a1 : (m, n) ndarray
        Position coefficients [1/s²]; exactly zero when f(y, 0) = 0.
    a2 : (m, n) ndarray
        Velocity coefficients [1/s].

    Raises
    ------
    DimensionError
        (a ``ValueError``) for shape mismatches, or a result of `f` that is not an
        ``(m,)`` vector: ``"ydot: expected (3,), got (2,)"``.
    ValueError
        For non-finite values (of the arguments or of `f`) and kappa <= 0.

    Notes
    -----
    Paper eqs. (4)-(12). Velocities are eliminated first, in the order
    x21, x22, ..., x2n (eq. 8): column j of a2 is

        [f(y, 0_{<j}, ẏ_j, ẏ_{>j}) - f(y, 0_{<=j}, ẏ_{>j})] / ẏ_j,

    so that a2 ẏ = f(y, ẏ) - f(y, 0) telescopes. Then the positions x11, ..., x1n
    are differenced on f(·, 0) against the reference point y_r = 0 (eq. 10):
    column i of a1 is [f(0_{<i}, y_i, y_{>i}, 0) - f(0_{<=i}, y_{>i}, 0)] / y_i, so
    a1 y = f(y, 0) - f(0, 0). Hence

        a1 y + a2 ẏ = f(y, ẏ) - f(0, 0),

    which equals f(y, ẏ) when f(0, 0) = 0 (required for exactness). When
    f(y, 0) evaluates to exactly zero (the paper's assumption (7), as for the
    robot with gravity moved into the input, eq. 3), a1 = 0 is returned without
    evaluating the position differences (eqs. 11-12); then a2 ẏ = f(y, ẏ) holds
    exactly even if f(0, 0) != 0.

    Zero rule (the paper's κ): a component v_j with ``|v_j| < kappa`` (including
    exact zeros) gets the column ``[f(.., s_j, ..) - f(.., 0, ..)] / s_j`` with
    the step ``s_j = kappa·sign(v_j)`` (``+kappa`` for zero), a one-sided
    difference quotient that approximates the partial derivative. The
    component itself is not changed, so exact zeros keep the identity exact; for
    ``0 < |v_j| < kappa`` the identity error is at most
    ``0.5·kappa·|v_j|·max|∂²f/∂v_j²| <= 0.5·kappa²·|f''|`` (5e-17·|f''| for the
    default), i.e. below rounding at ordinary scales. Without the rule a
    component of, say, 1e-300 would divide rounding noise by 1e-300.

    Cost: n + 1 evaluations of f along the velocity path (one fewer per exact
    zero component) plus one per component below kappa, and up to n more for
    the positions unless f(y, 0) == 0.

    Examples
    --------
    >>> import numpy as np
    >>> f = lambda y, v: np.array([np.sin(y[0]) * v[0] * v[1], v[0] ** 2])
    >>> y, v = np.array([0.3, -0.2]), np.array([1.5, 0.7])
    >>> a1, a2 = difference_decomposition(f, y, v)
    >>> bool(np.allclose(a1 @ y + a2 @ v, f(y, v), rtol=1e-14, atol=0))
    True
    >>> bool(np.all(a1 == 0))
    True
    """
    y_arr, ydot_arr = _check_state(y, ydot)
    kappa = check_real("kappa", kappa, lo=0.0, lo_open=True)
    fe = evaluator(f, None)
    return difference_coefficients(batch_of(fe), fe, y_arr, ydot_arr, kappa)


def tangent_linearization(
    f: Drift,
    y: ArrayLike,
    ydot: ArrayLike,
    eps: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Tangent (Jacobian) linearization of f(y, ẏ) with its affine remainder.

    Parameters
    ----------
    f : callable
        Drift ``f(y, ydot) -> (m,)`` [m/s² or rad/s²].
    y : (n,) array_like
        Positions [m, rad].
    ydot : (n,) array_like
        Velocities [m/s, rad/s].
    eps : float > 0, optional
        Relative step of the central differences: component j is perturbed by
        ``h_j = eps·max(1, |x_j|)``. Default ``cbrt(machine eps) ≈ 6.1e-6``, the
        step that balances truncation (O(h²)) and rounding (O(eps/h)) errors.

    Returns
    -------
    a1 : (m, n) ndarray
        ∂f/∂y at the point [1/s²].
    a2 : (m, n) ndarray
        ∂f/∂ẏ at the point [1/s].
    d : (m,) ndarray
        Affine remainder ``f(y, ẏ) - a1 y - a2 ẏ`` [m/s²], so that
        ``a1 y + a2 ẏ + d = f(y, ẏ)`` at the point.

    Raises
    ------
    DimensionError
        (a ``ValueError``) for shape mismatches.
    ValueError
        For non-finite values or eps <= 0.

    Notes
    -----
    The comparison case for the paper's exact linearization (eqs. 4-12): the
    first-order Taylor model f ≈ f(X0) + ∂f/∂X (X - X0), written in the SDC form
    of eq. (13) plus a constant term d. See :func:`gpcbench.control.compose.continuous_model`
    for how d enters the state-space model. Costs 4n + 1 evaluations of f.

    Examples
    --------
    >>> import numpy as np
    >>> f = lambda y, v: np.array([np.sin(y[0]) + v[0] ** 2])
    >>> a1, a2, d = tangent_linearization(f, [0.0], [1.0])
    >>> np.round([a1[0, 0], a2[0, 0], d[0]], 8).tolist()
    [1.0, 2.0, -1.0]
    """
    y_arr, ydot_arr = _check_state(y, ydot)
    if eps is None:
        eps = float(np.finfo(float).eps ** (1.0 / 3.0))
    eps = check_real("eps", eps, lo=0.0, lo_open=True)
    n = y_arr.shape[0]
    fe = evaluator(f, None)
    f0 = fe(y_arr.copy(), ydot_arr.copy())
    m = f0.shape[0]

    def jacobian(x: Array, fx: Callable[[Array], Array]) -> Array:
        jac = np.empty((m, n))
        for j in range(n):
            h = eps * max(1.0, abs(x[j]))
            xp, xm = x.copy(), x.copy()
            xp[j] += h
            xm[j] -= h
            # Divide by the step actually taken (x ± h is rounded).
            jac[:, j] = (fx(xp) - fx(xm)) / (xp[j] - xm[j])
        return jac

    a1 = jacobian(y_arr, lambda q: fe(q, ydot_arr.copy()))
    a2 = jacobian(ydot_arr, lambda v: fe(y_arr.copy(), v))
    d = f0 - a1 @ y_arr - a2 @ ydot_arr
    return a1, a2, d
