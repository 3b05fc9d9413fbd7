"""Exact linearization by differences and tangent linearization of ÿ = f(y, ẏ).

The paper's "exact linearization" (eqs. 4-12) writes the nonlinear drift of the
equations of motion ÿ = f(y, ẏ) + g(y) u (eq. 1) as

    f(y, ẏ) = a1(y, ẏ) y + a2(y, ẏ) ẏ,

where every column of a1 and a2 is a divided difference taken along a fixed
coordinate order so that the sum telescopes. This is a state-dependent
coefficient (SDC) factorization: exact at the current state, not a tangent
approximation. :func:`tangent_linearization` gives the ordinary Jacobian
linearization with an affine remainder, for comparison.

The module also holds :func:`check_array` and :func:`check_int`, the argument
checkers shared by the numerics modules (``linearize``, ``discretize``, ``gpc``, ``observer``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench.errors import ConfigError

__all__ = ["check_array", "check_int", "difference_decomposition", "tangent_linearization"]

Drift = Callable[[NDArray[np.float64], NDArray[np.float64]], ArrayLike]


def check_array(
    name: str,
    value: Any,
    shape: tuple[int | None, ...],
    *,
    finite: bool = True,
) -> NDArray[np.float64]:
    """Convert `value` to a float array and check its shape.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : array_like
        The value to check.
    shape : tuple of int or None
        Expected shape; ``None`` matches any length along that axis.
    finite : bool, optional
        Also require every element to be finite (default True).

    Returns
    -------
    ndarray of float64
        `value` as a float array (no copy when it already is one).

    Raises
    ------
    ConfigError
        (a ``ValueError``) ``"<name>: expected shape (6,), got (5,)"`` or
        ``"<name> must be finite"``.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected a numeric array, got {type(value).__name__}") from exc
    if arr.shape != shape and (arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=False)
    )):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape)
        want += ",)" if len(shape) == 1 else ")"
        raise ConfigError(f"{name}: expected shape {want}, got {arr.shape}")
    # Small arrays (states, references): math.isfinite beats the ufunc's call overhead.
    if finite and not (
        all(map(math.isfinite, arr.ravel().tolist())) if arr.size <= 16 else np.isfinite(arr).all()
    ):
        raise ConfigError(f"{name} must be finite (no NaN or inf)")
    return arr


def check_int(name: str, value: Any, lo: int, hi: int | None = None, rule: str = "") -> int:
    """Check an integer argument in ``lo..hi``; raise ConfigError naming it otherwise."""
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool)
    if ok and value >= lo and (hi is None or value <= hi):
        return int(value)
    if not rule:
        rule = f">= {lo}" if hi is None else f"in {lo}..{hi}"
    raise ConfigError(f"{name} must be an integer {rule}, got {value!r}")


def _check_state(y: ArrayLike, ydot: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    y_arr = check_array("y", y, (None,))
    ydot_arr = check_array("ydot", ydot, (y_arr.shape[0],))
    if y_arr.shape[0] < 1:
        raise ConfigError("y: expected shape (n,) with n >= 1, got (0,)")
    return y_arr, ydot_arr


def _evaluator(
    f: Drift, m: int | None, finite: bool = True
) -> Callable[[NDArray, NDArray], NDArray]:
    """Wrap f: float result of shape (m,) (m taken from the first call when None).

    ``finite=False`` skips the per-call finiteness check (the controller checks
    its final cost instead).
    """
    expected = [m]

    def call(y: NDArray[np.float64], ydot: NDArray[np.float64]) -> NDArray[np.float64]:
        # Copy: a model that returns one reused buffer must not alias earlier results.
        out = np.array(f(y, ydot), dtype=float)
        if out.ndim != 1 or (expected[0] is not None and out.shape[0] != expected[0]):
            want = "(m,)" if expected[0] is None else f"({expected[0]},)"
            raise ConfigError(f"f(y, ydot): expected a result of shape {want}, got {out.shape}")
        if finite and not np.isfinite(out).all():
            raise ConfigError(f"f(y, ydot) returned non-finite values {out} at y={y}, ydot={ydot}")
        expected[0] = out.shape[0]
        return out

    return call


def _telescope(
    fx: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    v: NDArray[np.float64],
    f_start: NDArray[np.float64],
    kappa: float,
    cols: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Divided differences of ``fx`` along v -> 0, one coordinate at a time.

    Column j is ``[fx(P_{j-1}) - fx(P_j)] / v_j`` where ``P_j`` is v with its
    components 0..j set to zero (``P_{-1} = v``); ``f_start = fx(v)``. Components
    with ``|v_j| < kappa`` use the step ``s_j = ±kappa`` instead:
    ``[fx(P_j + s_j e_j) - fx(P_j)] / s_j``. Returns ``fx(P_{n-1})`` (= fx(0)).
    """
    n = v.shape[0]
    vl = v.tolist()  # scalar logic on Python floats: cheaper than numpy at n = 3
    vals = np.empty((n + 1, f_start.shape[0]))
    vals[0] = f_start
    point = v.copy()
    for j in range(n):
        point[j] = 0.0
        # A zero component leaves the path point unchanged: reuse the evaluation.
        vals[j + 1] = vals[j] if vl[j] == 0.0 else fx(point)
    numer = vals[:-1] - vals[1:]
    tiny = [j for j in range(n) if abs(vl[j]) < kappa]
    if tiny:
        steps = v.copy()
        for j in tiny:
            steps[j] = -kappa if vl[j] < 0.0 else kappa
            point[:] = v
            point[: j + 1] = 0.0
            point[j] = steps[j]
            numer[j] = fx(point) - vals[j + 1]
    else:
        steps = v
    np.divide(numer.T, steps, out=cols)
    return vals[n]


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
    ConfigError
        (a ``ValueError``) for shape mismatches, non-finite values, kappa <= 0,
        or a result of `f` that is not a finite ``(m,)`` vector.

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
    if isinstance(kappa, bool) or not (np.isfinite(kappa) and kappa > 0):
        raise ConfigError(f"kappa must be a finite number > 0, got {kappa!r}")
    return _difference(_evaluator(f, None), y_arr, ydot_arr, float(kappa))


def _difference(
    fe: Callable[[NDArray, NDArray], NDArray],
    y: NDArray[np.float64],
    ydot: NDArray[np.float64],
    kappa: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Core of :func:`difference_decomposition` without argument checks.

    ``fe`` must return float arrays of one fixed shape (m,); the arrays passed
    to it are work arrays that change after it returns.
    """
    n = y.shape[0]
    f_full = fe(y, ydot)
    m = f_full.shape[0]
    a1 = np.zeros((m, n))
    a2 = np.empty((m, n))

    # Velocities first (eq. 8): path (y, ẏ) -> (y, 0).
    f_rest = _telescope(lambda v: fe(y, v), ydot, f_full, kappa, a2)

    # Positions on f(., 0) against y_r = 0; zero numerators (eq. 12) give a1 = 0.
    if f_rest.any():
        zero_v = np.zeros(n)
        _telescope(lambda q: fe(q, zero_v), y, f_rest, kappa, a1)
    return a1, a2


def _difference_batched(
    fb: Callable[[NDArray, NDArray], ArrayLike],
    fe: Callable[[NDArray, NDArray], NDArray],
    y: NDArray[np.float64],
    ydot: NDArray[np.float64],
    kappa: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`_difference` with the whole velocity path in one batched call.

    ``fb(y, V)`` returns f(y, V[i]) for every row of V (k, n) as a (k, m) array, e.g.
    :meth:`gpcbench.control.model.RobotModel.drift_batch`, which factors M(y) once for all rows.
    Every point of the velocity path is known in advance (P_{-1} = ẏ, P_j = ẏ with
    components 0..j zeroed, plus the ±kappa points of the zero rule), so this is one call
    instead of n + 1. The differences and divisions are the same operations as in
    :func:`_telescope`, so the result equals :func:`_difference` exactly when the rows of
    ``fb`` equal ``f``. The position part (only needed when f(y, 0) != 0) uses ``fe``.
    """
    n = y.shape[0]
    vl = ydot.tolist()
    # Rows: P_{-1} = ẏ, then the path points P_j whose component j is non-zero (a zero
    # component leaves the point unchanged and reuses the previous value), then the
    # zero-rule points P_j + s_j e_j.
    path = [j for j in range(n) if vl[j] != 0.0]
    tiny = [j for j in range(n) if abs(vl[j]) < kappa]
    k = 1 + len(path) + len(tiny)
    # The points as Python lists (a handful of floats: cheaper than numpy row writes).
    rows = [vl]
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
    steps = np.array(step_list) if tiny else ydot
    pts = np.array(rows)
    res = np.asarray(fb(y, pts), dtype=float)
    if res.ndim != 2 or res.shape[0] != k:
        raise ConfigError(f"drift_batch(y, V): expected a result of shape ({k}, m), got {res.shape}")
    m = res.shape[1]
    if not tiny and len(path) == n:
        # No zero or tiny component (the common case): the rows are the path itself.
        vals = res
        row = k
    else:
        vals = np.empty((n + 1, m))
        vals[0] = res[0]
        row = 1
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
    a2 = np.empty((m, n))
    np.divide(numer.T, steps, out=a2)
    a1 = np.zeros((m, n))
    f_rest = vals[n]
    if any(f_rest.tolist()):  # (list: cheaper than ndarray.any() for a few values)
        zero_v = np.zeros(n)
        _telescope(lambda q: fe(q, zero_v), y, f_rest, kappa, a1)
    return a1, a2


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
    ConfigError
        (a ``ValueError``) for shape mismatches, non-finite values or eps <= 0.

    Notes
    -----
    The comparison case for the paper's exact linearization (eqs. 4-12): the
    first-order Taylor model f ≈ f(X0) + ∂f/∂X (X - X0), written in the SDC form
    of eq. (13) plus a constant term d. See :func:`gpcbench.control.gpc.continuous_model`
    for how d enters the state-space model. Costs 4n + 1 evaluations of f.
    """
    y_arr, ydot_arr = _check_state(y, ydot)
    if eps is None:
        eps = float(np.finfo(float).eps ** (1.0 / 3.0))
    if isinstance(eps, bool) or not (np.isfinite(eps) and eps > 0):
        raise ConfigError(f"eps must be a finite number > 0, got {eps!r}")
    n = y_arr.shape[0]
    fe = _evaluator(f, None)
    f0 = fe(y_arr.copy(), ydot_arr.copy())
    m = f0.shape[0]

    def jacobian(x: NDArray[np.float64], fx: Callable[[NDArray], NDArray]) -> NDArray:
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
