"""Discretization of Ẋ = Ac X + Bc u under a zero-order hold.

Two methods, paper eq. (15):

- ``"series"``: the truncated exponential series the paper uses (finite time,
  a fixed number of matrix products, evaluated in Horner form);
- ``"zoh"``: the exact zero-order hold via ``scipy.linalg.expm`` of the
  augmented matrix ``[[Ac, Bc], [0, 0]]·dt``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_choice, check_int, check_real, format_shape
from gpcbench.errors import DimensionError

__all__ = ["DEFAULT_SERIES_ORDER", "INCREMENTS", "METHODS", "SeriesEvaluator", "discrete_increment", "discretize",
           "discretize_augmented", "series_sum"]

Array = NDArray[np.float64]

#: Default truncation order K of the series (15). At dt = 0.02 s on robot-like
#: models (Ac = [[0, I], [a1, a2]] or its incremental extension, |a2_ij| <= 10 1/s,
#: |g_ij| = 0.1-0.3 1/kg) the worst relative error against the exact ZOH over 2000
#: random models is 1.7e-14 for K = 12 (4.7e-13 for K = 11, 2.0e-6 for K = 6);
#: ``tests/test_discretize.py`` prints the table.
DEFAULT_SERIES_ORDER = 12

#: Accepted values of ``method``.
METHODS = ("series", "zoh")
#: Forms of the incremental model: the paper's ũ = u̇ held over the sample, or the step Δu = δ ũ.
INCREMENTS = ("continuous", "discrete")


class SeriesEvaluator:
    """Truncated exponential series of the augmented matrix, with reusable buffers.

    For ``Maug = [[Ac, Bc], [0, 0]]·δ``, ``Σ_{k=0}^{K} Maug^k / k! = [[A, B], [0, I]]``
    with exactly the truncated A and B of eq. (15). The powers are formed by
    doubling (``P[n:2n] = P[0:n] · M^n``, about 2·log2 K batched products) and
    summed with one product by the coefficient vector 1/k!. That is the same
    polynomial as the Horner form but needs ~8 instead of ~3K small numpy calls,
    which is what dominates at these sizes (12.6 µs against 25-33 µs for Horner,
    6 states / 4 inputs, K = 12). :func:`discretize` and the controller both run it.

    Parameters
    ----------
    nx, nu : int
        Numbers of states and inputs.
    order : int >= 1
        Series order K.
    """

    def __init__(self, nx: int, nu: int, order: int):
        n = nx + nu
        self.nx = nx
        self.powers = P = np.empty((order + 1, n, n))
        P[0] = np.eye(n)
        self.coef = 1.0 / np.array([math.factorial(k) for k in range(order + 1)], dtype=float)
        self._power = np.empty((n, n))
        self._sum = np.empty(n * n)
        E = self._sum.reshape(n, n)
        self._A, self._B = E[:nx, :nx], E[:nx, nx:]
        #: :func:`series_sum`, or its compiled form (:mod:`~gpcbench.control.sample_kernel`).
        self.kernel: Callable[..., None] = series_sum

    def run(self, aug: Array, dt: float) -> tuple[Array, Array]:
        """Evaluate the series of ``aug·dt``.

        Parameters
        ----------
        aug : (nx+nu, nx+nu) ndarray
            ``[[Ac, Bc], [0, 0]]``.
        dt : float
            Sample time δ [s].

        Returns
        -------
        A : (nx, nx) ndarray
            View of an internal buffer, overwritten by the next call.
        B : (nx, nu) ndarray
            View of an internal buffer.
        """
        self.kernel(self.powers, self.coef, aug, dt, self._power, self._sum)
        return self._A, self._B


def series_sum(P: Array, coef: Array, aug: Array, dt: float, power: Array, total: Array) -> None:
    """Fill `total` with ``Σ_k coef[k] (aug·dt)^k`` (no checks): :meth:`SeriesEvaluator.run`'s work.

    Parameters
    ----------
    P : (K+1, n, n) ndarray
        Buffer of the powers, ``P[0] = I`` on entry.
    coef : (K+1,) ndarray
        The coefficients 1/k!.
    aug : (n, n) ndarray
        ``[[Ac, Bc], [0, 0]]``.
    dt : float
        Sample time δ [s].
    power : (n, n) ndarray
        Work buffer.
    total : (n·n,) ndarray
        The sum, row by row.

    Notes
    -----
    The powers by doubling: step i multiplies the stacked powers ``P[:cnt]`` (one 2-D
    (cnt·n, n) block) by ``M^filled = P[filled-1] M`` into ``P[filled:filled+cnt]``. Plain numpy
    calls that numba compiles too: the compiled model stages run this same function.
    """
    k1, n = P.shape[0], P.shape[1]
    M = P[1]
    np.multiply(aug, dt, M)
    filled = 2
    while filled < k1:
        cnt = min(filled, k1 - filled)
        np.dot(P[filled - 1], M, power)
        np.dot(P[:cnt].reshape(cnt * n, n), power, P[filled : filled + cnt].reshape(cnt * n, n))
        filled += cnt
    np.dot(coef, P.reshape(k1, n * n), total)


def discretize_augmented(series: SeriesEvaluator, aug: Array, dt: float, method: str) -> tuple[Array, Array]:
    """Discretize ``aug = [[Ac, Bc], [0, 0]]`` by `method` (no checks): the controller's per-sample call.

    Parameters
    ----------
    series : SeriesEvaluator
        The buffers for ``"series"`` (its ``nx`` also splits the ``"zoh"`` result).
    aug : (nx+nu, nx+nu) ndarray
        The augmented continuous model.
    dt : float
        Sample time δ [s].
    method : {"series", "zoh"}
        As :func:`discretize`.

    Returns
    -------
    A : (nx, nx) ndarray
    B : (nx, nu) ndarray
        Views of a buffer (series) or of a fresh array (zoh).
    """
    if method == "series":
        return series.run(aug, dt)
    n = series.nx
    E = scipy.linalg.expm(aug * dt)
    return E[:n, :n], E[:n, n:]


def _augment(Ac: Array, Bc: Array) -> Array:
    nx, nu = Bc.shape
    aug = np.zeros((nx + nu, nx + nu))
    aug[:nx, :nx] = Ac
    aug[:nx, nx:] = Bc
    return aug


def _series(
    Ac: Array, Bc: Array, dt: float, order: int
) -> tuple[Array, Array]:
    """Evaluate the truncated series (no checks)."""
    nx, nu = Bc.shape
    A, B = SeriesEvaluator(nx, nu, order).run(_augment(Ac, Bc), dt)
    return A.copy(), B.copy()


def _zoh(
    Ac: Array, Bc: Array, dt: float
) -> tuple[Array, Array]:
    """Compute the exact ZOH via the augmented matrix exponential (no checks)."""
    nx = Bc.shape[0]
    E = scipy.linalg.expm(_augment(Ac, Bc) * dt)
    return E[:nx, :nx].copy(), E[:nx, nx:].copy()


def discretize(
    Ac: ArrayLike,
    Bc: ArrayLike,
    dt: float,
    method: str = "series",
    order: int = DEFAULT_SERIES_ORDER,
) -> tuple[Array, Array]:
    """Discretize a continuous state-space model under a zero-order hold.

    Parameters
    ----------
    Ac : (nx, nx) array_like
        Continuous state matrix [1/s], e.g. ``[[0, I], [a1, a2]]`` (eq. 14).
    Bc : (nx, nu) array_like
        Continuous input matrix, e.g. ``[0; g(y)]``.
    dt : float > 0
        Sample time δ [s].
    method : {"series", "zoh"}, optional
        ``"series"`` (default): truncated exponential series of order `order`;
        ``"zoh"``: exact, via ``scipy.linalg.expm`` (`order` is ignored).
    order : int >= 1, optional
        Truncation order K of the series (default :data:`DEFAULT_SERIES_ORDER`
        = 12, which meets 1e-12 relative error at dt = 0.02 s on robot-like
        models; see Notes).

    Returns
    -------
    A : (nx, nx) ndarray
        Discrete state matrix.
    B : (nx, nu) ndarray
        Discrete input matrix, so that ``X(k+1) = A X(k) + B u(k)`` (eq. 16).

    Raises
    ------
    DimensionError
        (a ``ValueError``) for shape mismatches: ``"Bc: expected (2, n), got (3, 1)"``.
    ValueError
        For non-finite entries, dt <= 0, an unknown method or order < 1.

    Notes
    -----
    Paper eq. (15): ``A = e^{Ac δ}``, ``B = ∫_0^δ e^{Ac τ} dτ Bc``. The series
    method truncates both expansions after K terms,

        A = Σ_{k=0}^{K} (Ac δ)^k / k!,   B = Σ_{k=1}^{K} Ac^{k-1} δ^k / k! · Bc,

    evaluated as the truncated series of the augmented matrix
    ``Maug = [[Ac, Bc], [0, 0]]·δ``: ``Σ_{k=0}^{K} Maug^k/k! = [[A, B], [0, I]]``.
    The powers are formed by doubling (about 2·log2 K batched products) and
    summed with one product by the coefficients 1/k!; this is the same
    polynomial as the Horner form ``A = I + Acδ Ψ``, ``B = δ Ψ Bc`` with
    ``Ψ = I + Acδ/2 (I + Acδ/3 (… (I + Acδ/K)))`` but takes ~8 rather than ~3K
    small numpy calls (12.6 µs against 25-33 µs for Horner at nx = 6, nu = 4,
    K = 12 on the reference machine).
    The truncation error is about ``‖Acδ‖^{K+1} / (K+1)!``. The worst relative
    error (max abs difference over max abs entry, A and B) against ``"zoh"``
    on 2000 random robot-like models (|a2_ij| <= 10 1/s, |g_ij| in 0.1-0.3,
    dt = 0.02 s, absolute and incremental forms) was:

    ====  =======  ====  =======
    K     error    K     error
    ====  =======  ====  =======
    6     2.0e-6   10    1.2e-11
    8     6.1e-9   11    4.7e-13
    9     2.9e-10  12    1.7e-14
    ====  =======  ====  =======

    Examples
    --------
    >>> import numpy as np
    >>> Ac = np.array([[0.0, 1.0], [0.0, 0.0]]); Bc = np.array([[0.0], [1.0]])
    >>> A, B = discretize(Ac, Bc, 0.1)
    >>> A.round(3).tolist(), B.round(4).ravel().tolist()
    ([[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1])
    """
    Ac_arr = check_array("Ac", Ac, (None, None))
    nx = Ac_arr.shape[0]
    if Ac_arr.shape != (nx, nx) or nx < 1:
        raise DimensionError(f"Ac: expected a square (nx, nx) array, got {format_shape(Ac_arr.shape)}")
    Bc_arr = check_array("Bc", Bc, (nx, None))
    dt = check_real("dt", dt, lo=0.0, lo_open=True, unit="s")
    method = check_choice("method", method, METHODS)
    order = check_int("order", order, 1)
    if method == "zoh":
        return _zoh(Ac_arr, Bc_arr, dt)
    return _series(Ac_arr, Bc_arr, dt, order)


def discrete_increment(A: Array, B_acc: Array, a12: Array, g: Array, dt: float) -> tuple[Array, Array]:
    """Discrete incremental model on the state [y, ẏ, ÿ⁻] with the step Δu = δ·ũ (reference/gpc.md §9).

    Parameters
    ----------
    A : (2ny, 2ny) ndarray
        ZOH discretization of ``[[0, I], [a1, a2]]`` (state [y, ẏ]).
    B_acc : (2ny, ny) ndarray
        ZOH input matrix of an acceleration held over the sample (``Bc = [0; I]``).
    a12 : (ny, 2ny) ndarray
        ``[a1, a2]``: the state part of ÿ = a1 y + a2 ẏ + g u.
    g : (ny, nu) ndarray
        Input matrix.
    dt : float
        Sample time δ [s].

    Returns
    -------
    A_xi : (3ny, 3ny) ndarray
    B_xi : (3ny, nu) ndarray
        ``ξ(k+1) = A_xi ξ(k) + B_xi ũ(k)`` for ξ = [y, ẏ, ÿ⁻] with ÿ⁻(k) = a1 y + a2 ẏ + g u(k-1)
        (+ a constant disturbance): the acceleration just before sample k, under the input held
        over the previous sample. The input is the rate ũ, applied as the step u(k) = u(k-1) + δ ũ
        held over the sample, so the model describes the ZOH plant exactly (nominal, no friction).

    Notes
    -----
    The acceleration held over [t_k, t_k+1) is a = ÿ⁻(k) - K x(k) + g Δu (K = ``a12``), so
    x⁺ = A x + B_acc a and ÿ⁻⁺ = K x⁺ + a. With K = 0 this is ξ⁺ = [[A, B_acc], [0, I]] ξ +
    [[B_acc g], [g]] Δu, the standard velocity form with u(k-1) replaced by its acceleration.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[1.0, 0.1], [0.0, 1.0]]); B = np.array([[0.005], [0.1]])
    >>> A_xi, B_xi = discrete_increment(A, B, np.zeros((1, 2)), np.eye(1), 0.1)
    >>> A_xi.tolist(), B_xi.round(6).ravel().tolist()
    ([[1.0, 0.1, 0.005], [0.0, 1.0, 0.1], [0.0, 0.0, 1.0]], [0.0005, 0.01, 0.1])
    """
    n, ny = B_acc.shape
    F = A - B_acc @ a12
    A_xi = np.empty((n + ny, n + ny))
    A_xi[:n, :n] = F
    A_xi[:n, n:] = B_acc
    A_xi[n:, :n] = a12 @ F - a12
    A_xi[n:, n:] = a12 @ B_acc
    A_xi[n:, n:] += np.eye(ny)
    Bg = B_acc @ g
    B_xi = np.vstack((Bg, a12 @ Bg + g)) * dt
    return A_xi, B_xi
