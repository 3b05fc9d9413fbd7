"""Stacked output prediction ŷ = F X(k) + G U of a discrete state-space model (paper eqs. 23-24).

:func:`prediction_matrices` is the checked, one-call form; :class:`Predictor` holds the
buffers and the index table of one set of horizons and sizes, so that a controller can
rebuild F and G every sample without allocating (it is what :func:`prediction_matrices`
runs, too).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_int, format_shape
from gpcbench.errors import DimensionError

__all__ = ["Predictor", "check_horizons", "markov_table", "prediction_matrices"]

Array = NDArray[np.float64]


def check_horizons(N: Any, No: Any, Nu: Any) -> tuple[int, int, int]:
    """Check the prediction, insensitivity and control horizons.

    Parameters
    ----------
    N : int >= 1
        Prediction horizon.
    No : int in 0..N-1
        Insensitivity horizon.
    Nu : int in 1..N or None
        Control horizon; None means N.

    Returns
    -------
    N, No, Nu : int

    Raises
    ------
    ValueError
        ``"insensitivity_horizon No must be an integer in 0..N-1 (N = 10), got 10"``.

    Examples
    --------
    >>> check_horizons(10, 0, None)
    (10, 0, 10)
    """
    N = check_int("prediction_horizon N", N, 1)
    No = check_int("insensitivity_horizon No", No, 0, N - 1, f"in 0..N-1 (N = {N})")
    Nu = N if Nu is None else check_int("control_horizon Nu", Nu, 1, N, f"in 1..N (N = {N})")
    return N, No, Nu


@functools.lru_cache(maxsize=64)
def _g_index(N: int, No: int, Nu: int, incremental: bool, ny: int, nu: int) -> NDArray[np.intp]:
    """Flat index of every entry of G into the stacked Markov table Z.

    Z has shape (2N + 1, ny, nu): Z[0] = 0, Z[1 + k] = H_k = C A^k B and
    Z[1 + N + k] = S_k = H_0 + ... + H_k, k = 0..N-1. Output row block r (time
    k + No + r + 1) and input block i (time k + i) take H_{j-i} (j = No + r) when
    j >= i, else 0. Absolute algorithm: the last input block is held to the end
    of the horizon (move blocking), so it collects S_{j-i}.
    """
    j = np.arange(No, N)[:, None]
    i = np.arange(Nu)[None, :]
    lag = j - i
    blk = np.where(lag >= 0, 1 + lag, 0)
    if not incremental and Nu < N:
        # With Nu = N the held last input only reaches lag 0, where S_0 = H_0.
        blk[:, Nu - 1] = np.where(lag[:, Nu - 1] >= 0, 1 + N + lag[:, Nu - 1], 0)
    # Entry (r*ny + a, i*nu + b) of G is Z[blk[r, i], a, b].
    a = np.arange(ny)[None, :, None, None]
    b = np.arange(nu)[None, None, None, :]
    flat = blk[:, None, :, None] * (ny * nu) + a * nu + b
    idx: NDArray[np.intp] = flat.reshape((N - No) * ny, Nu * nu)
    idx.setflags(write=False)
    return idx


class Predictor:
    """Preallocated F, G of :func:`prediction_matrices` for fixed horizons and sizes.

    Parameters
    ----------
    N, No, Nu : int
        Prediction, insensitivity and control horizons (checked by the caller, see
        :func:`check_horizons`).
    incremental : bool
        Move handling beyond Nu, as in :func:`prediction_matrices`.
    nx, ny, nu : int
        Numbers of states, outputs and inputs.

    Notes
    -----
    :meth:`build` forms the powers C A^k by doubling (about log2 N products), the Markov
    parameters C A^k B with one product, and G with one indexed gather from a cached
    index table: no ``matrix_power`` calls and no per-block Python loop.
    """

    def __init__(self, N: int, No: int, Nu: int, incremental: bool, nx: int, ny: int, nu: int):
        self.N, self.No, self.Nu = N, No, Nu
        self.incremental = incremental
        # Cumulative sums S_k are only gathered for move blocking (absolute, Nu < N).
        self.blocking = not incremental and Nu < N
        self.idx = _g_index(N, No, Nu, incremental, ny, nu)
        self.O = O = np.empty((N + 1, ny, nx))  # O[k] = C A^k
        self.Z = Z = np.zeros((2 * N + 1, ny, nu))
        self.G = np.empty(self.idx.shape)
        self._squares = np.empty((max(1, N.bit_length()), nx, nx))  # A, A^2, A^4, ...
        self._z_flat = Z.reshape(-1)
        self._F = O[No + 1 :].reshape(-1, nx)
        #: :func:`markov_table`, or its compiled form (:mod:`~gpcbench.control.sample_kernel`).
        self.kernel: Callable[..., None] = markov_table

    def build(self, A: Array, B: Array, C: Array) -> tuple[Array, Array]:
        """Fill F and G for the model (A, B, C).

        Parameters
        ----------
        A : (nx, nx) ndarray
            Discrete state matrix.
        B : (nx, nu) ndarray
            Discrete input matrix.
        C : (ny, nx) ndarray
            Output matrix.

        Returns
        -------
        F : ((N-No)·ny, nx) ndarray
            View of an internal buffer, overwritten by the next call.
        G : ((N-No)·ny, Nu·nu) ndarray
            Internal buffer, overwritten by the next call.
        """
        N, Z = self.N, self.Z
        self.kernel(A, B, C, self.O, self._squares, Z)
        # Cumulative sums of the Markov parameters for move blocking.
        if self.blocking:
            np.cumsum(Z[1 : N + 1], axis=0, out=Z[N + 1 :])
        # mode="clip" (the indices are valid) skips numpy's buffered bounds-checked path.
        self._z_flat.take(self.idx, out=self.G, mode="clip")
        return self._F, self.G


def markov_table(A: Array, B: Array, C: Array, O: Array, squares: Array, Z: Array) -> None:
    """Fill O[k] = C A^k (k = 0..N) and Z[1 + k] = C A^k B (k < N) (no checks): :meth:`Predictor.build`'s work.

    Parameters
    ----------
    A : (nx, nx) ndarray
    B : (nx, nu) ndarray
    C : (ny, nx) ndarray
        The discrete model.
    O : (N+1, ny, nx) ndarray
        The powers C A^k.
    squares : (>= bit_length(N), nx, nx) ndarray
        Work buffer: A, A², A⁴, ...
    Z : (2N+1, ny, nu) ndarray
        The Markov table of :func:`_g_index` (rows 1..N filled here).

    Notes
    -----
    The powers by doubling, ``O[n:2n] = O[0:n] A^n`` (about log2 N products, the stacked blocks
    as one 2-D (cnt·ny, nx) matrix), the Markov parameters with one product. Plain numpy calls
    that numba compiles too: the compiled model stages run this same function.
    """
    N1, ny, nx = O.shape[0], O.shape[1], O.shape[2]
    N, nu = N1 - 1, B.shape[1]
    O[0] = C
    squares[0] = A
    np.dot(C, squares[0], O[1])
    filled, i = 2, 0
    while filled <= N:
        np.dot(squares[i], squares[i], squares[i + 1])
        i += 1
        cnt = min(filled, N1 - filled)
        np.dot(O[:cnt].reshape(cnt * ny, nx), squares[i], O[filled : filled + cnt].reshape(cnt * ny, nx))
        filled += cnt
    np.dot(O[:N].reshape(N * ny, nx), B, Z[1 : N + 1].reshape(N * ny, nu))


def prediction_matrices(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    N: int,
    No: int = 0,
    Nu: int | None = None,
    incremental: bool = False,
) -> tuple[Array, Array]:
    """Stacked prediction ŷ = F X(k) + G U over rows j = No+1..N.

    Parameters
    ----------
    A : (nx, nx) array_like
        Discrete state matrix (eq. 16).
    B : (nx, nu) array_like
        Discrete input matrix.
    C : (ny, nx) array_like
        Output matrix.
    N : int >= 1
        Prediction horizon.
    No : int in 0..N-1, optional
        Insensitivity horizon: output rows j = 1..No are dropped (default 0).
    Nu : int in 1..N, optional
        Control horizon, number of free input moves (default None = N).
    incremental : bool, optional
        How moves beyond Nu are treated. False (absolute algorithm): the last
        input is held to the end of the horizon (move blocking). True
        (incremental algorithm, U holds the increments ũ): the increments
        after Nu are zero, i.e. the block columns beyond Nu are dropped.

    Returns
    -------
    F : ((N-No)·ny, nx) ndarray
        Free-response matrix ``[C A^{No+1}; ...; C A^N]``.
    G : ((N-No)·ny, Nu·nu) ndarray
        Forced-response matrix; block (j, i) = ``C A^{j-1-i} B`` for i < j
        (j = No+1..N, i = 0..Nu-1), zero otherwise. Absolute with Nu < N: the
        last block column is ``Σ_{i >= Nu-1} C A^{j-1-i} B``.

    Raises
    ------
    DimensionError
        (a ``ValueError``) for inconsistent shapes: ``"B: expected (2, n), got (3, 1)"``.
    ValueError
        For non-finite entries, N < 1, No outside 0..N-1 or Nu outside 1..N.

    Notes
    -----
    Paper eqs. (23)-(24), with the horizons of criterion (17); computed by
    :class:`Predictor`.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[1.0, 1.0], [0.0, 1.0]]); B = np.array([[0.5], [1.0]])
    >>> F, G = prediction_matrices(A, B, np.array([[1.0, 0.0]]), N=3)
    >>> F.tolist()
    [[1.0, 1.0], [1.0, 2.0], [1.0, 3.0]]
    >>> G.tolist()
    [[0.5, 0.0, 0.0], [1.5, 0.5, 0.0], [2.5, 1.5, 0.5]]
    """
    A_arr = check_array("A", A, (None, None))
    nx = A_arr.shape[0]
    if A_arr.shape != (nx, nx) or nx < 1:
        raise DimensionError(f"A: expected a square (nx, nx) array, got {format_shape(A_arr.shape)}")
    B_arr = check_array("B", B, (nx, None))
    C_arr = check_array("C", C, (None, nx))
    N, No, Nu = check_horizons(N, No, Nu)
    ny, nu = C_arr.shape[0], B_arr.shape[1]
    pred = Predictor(N, No, Nu, bool(incremental), nx, ny, nu)
    F, G = pred.build(A_arr, B_arr, C_arr)
    return F.copy(), G
