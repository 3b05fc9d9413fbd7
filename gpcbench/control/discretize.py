"""Discretization of Ẋ = Ac X + Bc u under a zero-order hold.

Two methods, paper eq. (15):

- ``"series"``: the truncated exponential series the paper uses (finite time,
  a fixed number of matrix products, evaluated in Horner form);
- ``"zoh"``: the exact zero-order hold via ``scipy.linalg.expm`` of the
  augmented matrix ``[[Ac, Bc], [0, 0]]·dt``.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from gpcbench.control.linearize import check_array
from gpcbench.errors import ConfigError

__all__ = ["DEFAULT_SERIES_ORDER", "METHODS", "check_dt", "check_method", "discretize"]

#: Default truncation order K of the series (15). At dt = 0.02 s on robot-like
#: models (Ac = [[0, I], [a1, a2]] or its incremental extension, |a2_ij| <= 10 1/s,
#: |g_ij| = 0.1-0.3 1/kg) the worst relative error against the exact ZOH over 2000
#: random models is 1.7e-14 for K = 12 (4.7e-13 for K = 11, 2.0e-6 for K = 6);
#: ``tests/test_discretize.py`` prints the table.
DEFAULT_SERIES_ORDER = 12

#: Accepted values of ``method``.
METHODS = ("series", "zoh")


class _SeriesEvaluator:
    """Truncated exponential series of the augmented matrix, with reusable buffers.

    For ``Maug = [[Ac, Bc], [0, 0]]·δ``, ``Σ_{k=0}^{K} Maug^k / k! = [[A, B], [0, I]]``
    with exactly the truncated A and B of eq. (15). The powers are formed by
    doubling (``P[n:2n] = P[0:n] · M^n``, about 2·log2 K batched products) and
    summed with one product by the coefficient vector 1/k!. That is the same
    polynomial as the Horner form but needs ~8 instead of ~3K small numpy calls,
    which is what dominates at these sizes (12.6 µs against 25-33 µs for Horner,
    6 states / 4 inputs, K = 12).
    """

    def __init__(self, nx: int, nu: int, order: int):
        n = nx + nu
        self.nx = nx
        self.powers = np.empty((order + 1, n, n))
        self.powers[0] = np.eye(n)
        self.coef = 1.0 / np.array([math.factorial(k) for k in range(order + 1)], dtype=float)

    def run(self, aug: NDArray[np.float64], dt: float) -> tuple[NDArray, NDArray]:
        """Return views (A, B) of the series of ``aug·dt`` (aug is (nx+nu, nx+nu))."""
        P = self.powers
        k1 = P.shape[0]
        n = P.shape[1]
        np.multiply(aug, dt, out=P[1])
        filled = 2
        while filled < k1:
            # 2-D ndarray.dot (the stacked powers as one (cnt·n, n) block): half the call
            # overhead of a batched matmul at these sizes.
            power = P[filled - 1].dot(P[1])
            cnt = min(filled, k1 - filled)
            P[:cnt].reshape(cnt * n, n).dot(power, out=P[filled : filled + cnt].reshape(cnt * n, n))
            filled += cnt
        E = self.coef.dot(P.reshape(k1, -1)).reshape(n, n)
        return E[: self.nx, : self.nx], E[: self.nx, self.nx :]


def _augment(Ac: NDArray[np.float64], Bc: NDArray[np.float64]) -> NDArray[np.float64]:
    nx, nu = Bc.shape
    aug = np.zeros((nx + nu, nx + nu))
    aug[:nx, :nx] = Ac
    aug[:nx, nx:] = Bc
    return aug


def _series(
    Ac: NDArray[np.float64], Bc: NDArray[np.float64], dt: float, order: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Truncated series (no checks)."""
    nx, nu = Bc.shape
    A, B = _SeriesEvaluator(nx, nu, order).run(_augment(Ac, Bc), dt)
    return A.copy(), B.copy()


def _zoh(
    Ac: NDArray[np.float64], Bc: NDArray[np.float64], dt: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact ZOH via the augmented matrix exponential (no checks)."""
    nx = Bc.shape[0]
    E = scipy.linalg.expm(_augment(Ac, Bc) * dt)
    return E[:nx, :nx].copy(), E[:nx, nx:].copy()


def check_method(
    method: str, order: int, method_name: str = "method", order_name: str = "order"
) -> None:
    """Validate the discretization method and series order.

    Parameters
    ----------
    method : str
        Must be one of :data:`METHODS`.
    order : int
        Series order K, an integer >= 1.
    method_name, order_name : str, optional
        Argument names used in the error messages.

    Raises
    ------
    ConfigError
        (a ``ValueError``) naming the argument and the allowed values.
    """
    if method not in METHODS:
        allowed = ", ".join(map(repr, METHODS))
        raise ConfigError(f"{method_name} must be one of {allowed}, got {method!r}")
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 1:
        raise ConfigError(f"{order_name} must be an integer >= 1, got {order!r}")


def discretize(
    Ac: ArrayLike,
    Bc: ArrayLike,
    dt: float,
    method: str = "series",
    order: int = DEFAULT_SERIES_ORDER,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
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
    ConfigError
        (a ``ValueError``) for shape mismatches, non-finite entries, dt <= 0, an
        unknown method or order < 1.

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
        raise ConfigError(f"Ac: expected a square shape (nx, nx), got {Ac_arr.shape}")
    Bc_arr = check_array("Bc", Bc, (nx, None))
    check_dt(dt)
    check_method(method, order)
    if method == "zoh":
        return _zoh(Ac_arr, Bc_arr, float(dt))
    return _series(Ac_arr, Bc_arr, float(dt), int(order))


def check_dt(dt: float) -> None:
    """Validate a sample time.

    Parameters
    ----------
    dt : float
        Sample time δ [s]; must be a finite number > 0.

    Raises
    ------
    ConfigError
        (a ``ValueError``) ``"dt must be a finite number > 0 [s], got ..."``.
    """
    if (
        isinstance(dt, bool)
        or not isinstance(dt, int | float | np.floating | np.integer)
        or not (np.isfinite(dt) and dt > 0)
    ):
        raise ConfigError(f"dt must be a finite number > 0 [s], got {dt!r}")
