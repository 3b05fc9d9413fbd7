"""State-space GPC: model composition, prediction matrices, square-root solve, controller.

Paper sections 2.3-3.2: the SDC model of :mod:`gpcbench.control.linearize` is put in
state-space form (eq. 14, or eqs. 18-22 for the incremental algorithm),
discretized (:mod:`gpcbench.control.discretize`, eq. 15), turned into the stacked
prediction ŷ = F X(k) + G U (eqs. 23-24), and the quadratic criterion (17) is
minimized in its square-root form by an orthogonal-triangular decomposition
(eqs. 25-30). :class:`GPCController` repeats this every sample.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack

from gpcbench.control.discretize import (
    DEFAULT_SERIES_ORDER,
    _SeriesEvaluator,
    check_dt,
    check_method,
)
from gpcbench.control.linearize import (
    _difference,
    _difference_batched,
    _evaluator,
    check_array,
    check_int,
    tangent_linearization,
)
from gpcbench.errors import ConfigError, SimulationError

__all__ = [
    "LINEARIZATIONS",
    "RCOND_TOL",
    "VARIANTS",
    "ControllerModel",
    "GPCController",
    "GPCStep",
    "continuous_model",
    "prediction_matrices",
    "solve_square_root",
]

#: Accepted values of ``variant``.
VARIANTS = ("absolute", "incremental")

#: Stages of one GPC step, in execution-report order: the keys of :attr:`GPCStep.stage_times`.
#: The one definition; the log, the planner and the report take it from here.
STAGES = ("composition", "linearization", "discretization", "prediction", "solve")
#: Accepted values of ``linearization``.
LINEARIZATIONS = ("difference", "tangent")
#: R1 is treated as numerically singular when LAPACK's estimate of its reciprocal
#: 1-norm condition number is below this; the solve then falls back to the
#: minimum-norm least-squares solution (see :func:`solve_square_root`).
RCOND_TOL = 1e-12

Array = NDArray[np.float64]


# --------------------------------------------------------------------------- checks


def _check_horizons(N: Any, No: Any, Nu: Any) -> tuple[int, int, int]:
    N = check_int("prediction_horizon N", N, 1)
    No = check_int("insensitivity_horizon No", No, 0, N - 1, f"in 0..N-1 (N = {N})")
    Nu = N if Nu is None else check_int("control_horizon Nu", Nu, 1, N, f"in 1..N (N = {N})")
    return N, No, Nu


def _expand_weight(name: str, q: Any, length: int, unit: str, unit_len: int | None = None) -> Array:
    """Diagonal of a square-root weight from a scalar or a vector.

    Without ``unit_len``, a vector whose length divides ``length`` is tiled (one
    value per output/input, repeated per block). With ``unit_len``, only a
    scalar or a ``(unit_len,)`` vector is accepted.
    """
    try:
        arr = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected a number or a numeric vector, got {q!r}") from exc
    if unit_len is None:
        ok = arr.ndim == 1 and arr.shape[0] >= 1 and length % arr.shape[0] == 0
        shapes = f"({unit},) or ({length},)"
    else:
        ok = arr.shape == (unit_len,)
        shapes = f"({unit},) = ({unit_len},)"
    if arr.ndim == 0:
        vec = np.full(length, float(arr))
    elif ok:
        vec = np.tile(arr, length // arr.shape[0])
    else:
        raise ConfigError(f"{name}: expected a scalar or shape {shapes}, got shape {arr.shape}")
    if not np.isfinite(vec).all() or (vec < 0).any():
        raise ConfigError(f"{name} must be finite and >= 0, got {q!r}")
    return vec


# --------------------------------------------------------------------------- model


def continuous_model(
    a1: ArrayLike,
    a2: ArrayLike,
    g: ArrayLike,
    incremental: bool = False,
    d: ArrayLike | None = None,
) -> tuple[Array, Array, Array]:
    """Continuous state-space model of ÿ = a1 y + a2 ẏ (+ d) + g u.

    Parameters
    ----------
    a1 : (ny, ny) array_like
        Position coefficients [1/s²] (zero for the exact linearization).
    a2 : (ny, ny) array_like
        Velocity coefficients [1/s].
    g : (ny, nu) array_like
        Input matrix g(y) [1/kg or 1/(kg·m²)].
    incremental : bool, optional
        False (default): absolute model, state X = [y, ẏ], input u (eq. 14).
        True: incremental model, state X̃ = [y, ẏ, ÿ], input ũ = u̇ (eqs. 18-22).
    d : (ny,) array_like, optional
        Affine remainder of :func:`~gpcbench.control.linearize.tangent_linearization`
        [m/s²]. Absolute model: one constant state (value 1, derivative 0) is
        appended whose column carries d into the ÿ rows, so nx = 2 ny + 1.
        Incremental model: d is constant, so it drops out of the derivative
        (eq. 20) and is ignored (nx stays 3 ny); its effect is already in the
        estimated ÿ.

    Returns
    -------
    Ac : (nx, nx) ndarray
        ``[[0, I], [a1, a2]]`` (absolute), ``[[0, I, 0], [0, 0, I], [0, a1, a2]]``
        (incremental), with the extra ``d`` column/zero row when given.
    Bc : (nx, nu) ndarray
        ``[0; g]`` or ``[0; 0; g]``.
    C : (ny, nx) ndarray
        ``[I, 0]`` or ``[I, 0, 0]``: the outputs are the positions.

    Notes
    -----
    Paper eqs. (13)-(14) and (18)-(22). In the incremental model the
    coefficients are frozen when differentiating: y⃛ = a1 ẏ + a2 ÿ + g ũ (eq. 20).
    When the state X̃ comes from an observer on measured positions (not from the
    model), a constant unmodelled force ends up in the estimated ÿ, and the
    integrated input removes the steady-state offset.
    """
    a1_arr = check_array("a1", a1, (None, None))
    ny = a1_arr.shape[0]
    if a1_arr.shape != (ny, ny) or ny < 1:
        raise ConfigError(f"a1: expected a square shape (ny, ny), got {a1_arr.shape}")
    a2_arr = check_array("a2", a2, (ny, ny))
    g_arr = check_array("g", g, (ny, None))
    d_arr = None if d is None else check_array("d", d, (ny,))
    nu = g_arr.shape[1]
    eye = np.eye(ny)
    if incremental:
        nx = 3 * ny
        Ac = np.zeros((nx, nx))
        Ac[:ny, ny : 2 * ny] = eye
        Ac[ny : 2 * ny, 2 * ny :] = eye
        Ac[2 * ny :, ny : 2 * ny] = a1_arr
        Ac[2 * ny :, 2 * ny :] = a2_arr
        acc = slice(2 * ny, 3 * ny)
    else:
        nx = 2 * ny + (d_arr is not None)
        Ac = np.zeros((nx, nx))
        Ac[:ny, ny : 2 * ny] = eye
        Ac[ny : 2 * ny, :ny] = a1_arr
        Ac[ny : 2 * ny, ny : 2 * ny] = a2_arr
        if d_arr is not None:
            Ac[ny : 2 * ny, 2 * ny] = d_arr
        acc = slice(ny, 2 * ny)
    Bc = np.zeros((nx, nu))
    Bc[acc] = g_arr
    C = np.zeros((ny, nx))
    C[:, :ny] = eye
    return Ac, Bc, C


# --------------------------------------------------------------------------- prediction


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
    idx = flat.reshape((N - No) * ny, Nu * nu)
    idx.setflags(write=False)
    return idx


class _Predictor:
    """Buffers and index tables for F, G of one (N, No, Nu, variant, nx, ny, nu)."""

    def __init__(self, N: int, No: int, Nu: int, incremental: bool, nx: int, ny: int, nu: int):
        self.N, self.No, self.Nu = N, No, Nu
        self.incremental = incremental
        # Cumulative sums S_k are only gathered for move blocking (absolute, Nu < N).
        self.blocking = not incremental and Nu < N
        self.idx = _g_index(N, No, Nu, incremental, ny, nu)
        self.O = np.empty((N + 1, ny, nx))  # O[k] = C A^k
        self.Z = np.zeros((2 * N + 1, ny, nu))
        self.G = np.empty(self.idx.shape)

    def build(self, A: Array, B: Array, C: Array) -> tuple[Array, Array]:
        """Fill and return (F, G) (views of internal buffers)."""
        N, O, Z = self.N, self.O, self.Z
        ny, nx = O.shape[1], O.shape[2]
        # Powers C A^k by doubling: O[n:2n] = O[0:n] A^n (log2 N products). The stacked
        # blocks are multiplied as one 2-D (cnt·ny, nx) matrix with ndarray.dot, which has
        # half the call overhead of a batched matmul at these sizes.
        O[0] = C
        power = A
        filled = 1
        while True:
            cnt = min(filled, N + 1 - filled)
            O[:cnt].reshape(cnt * ny, nx).dot(power, out=O[filled : filled + cnt].reshape(cnt * ny, nx))
            filled += cnt
            if filled > N:
                break
            power = power.dot(power)
        # Markov parameters H_k = C A^k B once; cumulative sums for move blocking.
        O[:N].reshape(N * ny, nx).dot(B, out=Z[1 : N + 1].reshape(N * ny, -1))
        if self.blocking:
            np.cumsum(Z[1 : N + 1], axis=0, out=Z[N + 1 :])
        # mode="clip" (the indices are valid) skips numpy's buffered bounds-checked path.
        Z.reshape(-1).take(self.idx, out=self.G, mode="clip")
        F = O[self.No + 1 :].reshape(-1, O.shape[2])
        return F, self.G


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
    ConfigError
        (a ``ValueError``) for inconsistent shapes, non-finite entries, N < 1,
        No outside 0..N-1 or Nu outside 1..N.

    Notes
    -----
    Paper eqs. (23)-(24), with the horizons of criterion (17). The Markov
    parameters C A^k B are computed once (the powers C A^k by doubling, about
    log2 N products) and G is filled by one indexed gather from a cached
    index table, so no ``matrix_power`` calls and no per-block Python loop.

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
        raise ConfigError(f"A: expected a square shape (nx, nx), got {A_arr.shape}")
    B_arr = check_array("B", B, (nx, None))
    C_arr = check_array("C", C, (None, nx))
    N, No, Nu = _check_horizons(N, No, Nu)
    ny, nu = C_arr.shape[0], B_arr.shape[1]
    pred = _Predictor(N, No, Nu, bool(incremental), nx, ny, nu)
    F, G = pred.build(A_arr, B_arr, C_arr)
    return F.copy(), G


# --------------------------------------------------------------------------- solve


class _SquareRootSolver:
    """LAPACK square-root (QR) least squares for fixed sizes and weights.

    One Householder QR (``dgeqrf``) of the bordered matrix ``[A | b]`` with
    ``A = [Qy G; Qu]`` and ``b = [Qy (w - F x); 0]``: its triangular factor is
    ``[[R1, c1], [0, ±‖c2‖]]`` (paper eqs. 28-29), so ``Qᵀ b`` comes out of the
    same factorization and the cost is the square of one entry. Then one
    back-substitution (``dtrtrs``, eq. 30). LAPACK's unblocked QR skips the
    trailing zero rows of each Householder vector, which the diagonal Qu block
    provides, so this is cheaper than ``dgels`` (which adds norm scaling and a
    separate ``dormqr``) on these sizes, with the same arithmetic on A.
    """

    def __init__(self, rows: int, cols: int, qy: Array, qu: Array):
        self.R, self.M = rows, cols
        self.qy = qy
        self.qu = qu
        self.qy_col = qy[:, None]
        self.unit_qy = bool(np.all(qy == 1.0))  # λy = 1 (the default): skip the products
        self.qu_min = float(qu.min())
        self.qu_norm2 = float(qu @ qu)
        self.qy_max2 = float(qy.max()) ** 2
        # [[Qy G, Qy (w - F x)], [Qu, 0]] in Fortran order so dgeqrf works in place.
        self.stack = np.zeros((rows + cols, cols + 1), order="F")
        self.lower = np.asfortranarray(np.diag(qu))
        #: Free response F x of the last solve (the prediction reuses it).
        self.free = np.empty(rows)
        work, _ = lapack.dgeqrf_lwork(rows + cols, cols + 1)
        self.lwork = max(int(work), 1)

    def _well_posed(self, G: Array) -> bool:
        """Bound cond2(R1) without factorizing.

        R1ᵀR1 = AᵀA = GᵀQy²G + Qu², so σmin(R1) >= min(qu) and
        ‖R1‖₂ = ‖A‖₂ <= sqrt(max(qy)²‖G‖_F² + ‖qu‖²). If that ratio is below
        1/RCOND_TOL the LAPACK condition estimate is not needed.
        """
        if self.qu_min <= 0.0:
            return False
        g = G.reshape(-1)
        bound2 = self.qy_max2 * float(g.dot(g)) + self.qu_norm2
        return bound2 < (self.qu_min / RCOND_TOL) ** 2

    def solve(self, F: Array, G: Array, x: Array, w: Array) -> tuple[Array, float, bool]:
        """Return (U, cost, fallback_used) for the rows/columns of this solver."""
        R, M = self.R, self.M
        a = self.stack
        if self.unit_qy:
            a[:R, :M] = G
        else:
            np.multiply(self.qy_col, G, out=a[:R, :M])
        a[R:, :M] = self.lower
        r_top = a[:R, M]
        F.dot(x, out=self.free)
        np.subtract(w, self.free, out=r_top)
        if not self.unit_qy:
            r_top *= self.qy
        a[R:, M] = 0.0
        # Cheap sufficient test for a well-conditioned R1 (see _well_posed).
        well_posed = self._well_posed(G)
        qr, _, _, info = lapack.dgeqrf(a, lwork=self.lwork, overwrite_a=1)
        if info == 0 and not well_posed:
            # dtrcon's wrapper needs the square block (it ignores a leading dimension > n).
            rcond, _ = lapack.dtrcon(np.asfortranarray(qr[:M, :M]), norm="1", uplo="U", diag="N")
            well_posed = rcond > RCOND_TOL
        if info == 0 and well_posed:
            # R1 u = c1 on the leading M rows (lda = R + M: no copy of R1).
            sol, info = lapack.dtrtrs(qr[:, :M], qr[:, M:], lda=R + M)
            if info == 0:
                c2 = float(qr[M, M])
                return sol[:M, 0], c2 * c2, False
        return *self._min_norm(F, G, x, w), True

    def _min_norm(self, F: Array, G: Array, x: Array, w: Array) -> tuple[Array, float]:
        """Minimum-norm least-squares solution for a numerically singular R1."""
        a = np.vstack([self.qy_col * G, np.diag(self.qu)])
        b = np.concatenate([self.qy * (w - F @ x), np.zeros(self.M)])
        u, _, _, _ = scipy.linalg.lstsq(a, b, cond=RCOND_TOL, lapack_driver="gelsy")
        res = a @ u - b
        return u, float(res @ res)


def solve_square_root(
    F: ArrayLike,
    G: ArrayLike,
    x: ArrayLike,
    w: ArrayLike,
    qy: ArrayLike,
    qu: ArrayLike,
) -> tuple[Array, float]:
    """Minimize the square root of criterion (17) by orthogonal-triangular decomposition.

    Parameters
    ----------
    F : (R, nx) array_like
        Free-response matrix of :func:`prediction_matrices`, R = (N-No)·ny.
    G : (R, M) array_like
        Forced-response matrix, M = Nu·nu.
    x : (nx,) array_like
        Current state X(k) (or X̃(k) for the incremental model).
    w : (R,) or (N-No, ny) array_like
        Stacked references w(k+No+1), ..., w(k+N) [m, rad].
    qy : float or (ny,) or (R,) array_like, >= 0
        Square-root output weights (diagonal of Qy, λy). A vector whose length
        L divides R is repeated R/L times (one value per output, repeated per
        block row).
    qu : float or (nu,) or (M,) array_like, >= 0
        Square-root input weights (diagonal of Qu, λu), repeated the same way
        over the M columns.

    Returns
    -------
    u : (M,) ndarray
        The whole optimal input sequence (increments ũ for the incremental
        model); a controller applies the first nu entries.
    cost : float
        The criterion ``J = ‖Qy (F x + G u - w)‖² + ‖Qu u‖²`` at `u` (for the
        regular solve, ``‖c2‖²`` of eq. 29).

    Raises
    ------
    ConfigError
        (a ``ValueError``) for inconsistent shapes, non-finite entries or
        negative weights.

    Notes
    -----
    Paper eqs. (25)-(30). The over-determined system ``A u = b`` with
    ``A = [Qy G; Qu I]`` and ``b = [Qy (w - F x); 0]`` (eqs. 26-27) is reduced by a
    Householder QR, ``Qᵀ A = [R1; 0]``, ``Qᵀ b = [c1; c2]`` (eqs. 28-29), and
    ``u = R1⁻¹ c1`` by back-substitution (eq. 30; the paper's "R1ᵀ c1" is a
    typo). This is one LAPACK QR (``dgeqrf``) of ``[A | b]``, whose last column
    gives ``Qᵀ b`` (Q is never formed), and one ``dtrtrs`` back-substitution.

    Rank deficiency: with ``qu = 0`` and more inputs than outputs (4 drives, 3
    DOF), or weights that leave some moves out of the criterion, R1 is
    singular and the back-substitution would return huge or NaN values. When
    LAPACK's estimate of the reciprocal condition number of R1 (``dtrcon``) is
    below :data:`RCOND_TOL` = 1e-12, the solution is instead the
    minimum-norm least-squares solution, ``scipy.linalg.lstsq(A, b,
    cond=RCOND_TOL, lapack_driver="gelsy")`` (complete orthogonal
    factorization), which is also the limit of the regular solution as
    qu → 0. The cost is then evaluated directly.

    Examples
    --------
    >>> import numpy as np
    >>> F = np.zeros((2, 1)); G = np.eye(2)
    >>> u, cost = solve_square_root(F, G, [0.0], [1.0, 2.0], 1.0, 1.0)
    >>> u.round(12).tolist(), round(cost, 12)
    ([0.5, 1.0], 2.5)
    """
    F_arr = check_array("F", F, (None, None))
    R, nx = F_arr.shape
    G_arr = check_array("G", G, (R, None))
    M = G_arr.shape[1]
    if R < 1 or M < 1:
        raise ConfigError(f"G: expected a non-empty shape (R, M), got {G_arr.shape}")
    x_arr = check_array("x", x, (nx,))
    w_arr = np.asarray(w, dtype=float)
    if w_arr.ndim == 2 and w_arr.size == R:
        w_arr = w_arr.reshape(-1)
    w_arr = check_array("w", w_arr, (R,))
    qy_vec = _expand_weight("qy", qy, R, "ny")
    qu_vec = _expand_weight("qu", qu, M, "nu")
    solver = _SquareRootSolver(R, M, qy_vec, qu_vec)
    u, cost, _ = solver.solve(F_arr, G_arr, x_arr, w_arr)
    return u, cost


# --------------------------------------------------------------------------- controller


@runtime_checkable
class ControllerModel(Protocol):
    """The controller's view of the robot: ÿ = f(y, ẏ) + g(y) u (paper eq. 1).

    Attributes
    ----------
    ny : int
        Number of outputs = degrees of freedom (3 for the Sliding Star).
    nu : int
        Number of GPC inputs (4 drive forces or 3 generalized forces).
    """

    ny: int
    nu: int

    def drift(self, y: Array, ydot: Array) -> Array:
        """f(y, ẏ), shape (ny,) [m/s², rad/s²], with f(y, 0) = 0 (eqs. 3, 7)."""
        ...

    def input_matrix(self, y: Array) -> Array:
        """g(y), shape (ny, nu)."""
        ...

    def to_actuator(self, u: Array, y: Array) -> Array:
        """Map the GPC input u (nu,) to the actuator command (n_act,), e.g. u + F_g(y) (eq. 3)."""
        ...


@dataclass
class GPCStep:
    """Result of one :meth:`GPCController.step`.

    Attributes
    ----------
    actuator : (n_act,) ndarray
        Command to the drives, ``model.to_actuator(u, y)`` [N].
    u : (nu,) ndarray
        GPC input applied this sample (absolute value; for the incremental
        variant the integrated ``u(k-1) + dt·ũ(k)``).
    du : (nu,) ndarray or None
        Increment rate ũ(k) = u̇ [N/s] for the incremental variant, else None.
    cost : float
        Criterion (17) at the optimum (input term on ũ for the incremental variant).
    stage_times : dict of str to float
        Seconds spent in "composition", "linearization", "discretization",
        "prediction" and "solve".
    predicted : (N-No, ny) ndarray
        Predicted outputs ŷ(k+No+1), ..., ŷ(k+N) under the optimal sequence [m, rad].
    """

    actuator: Array
    u: Array
    du: Array | None
    cost: float
    stage_times: dict[str, float]
    predicted: Array


class GPCController:
    """Absolute or incremental state-space GPC with the model re-linearized every sample.

    Parameters
    ----------
    model : ControllerModel
        Controller's view of the robot (``ny``, ``nu``, ``drift``, ``input_matrix``,
        ``to_actuator``).
    dt : float > 0
        Sample time δ [s].
    prediction_horizon : int >= 1, optional
        N (default 10).
    control_horizon : int in 1..N, optional
        Nu (default None = N). Absolute: the last move is held (blocking);
        incremental: later increments are zero.
    insensitivity_horizon : int in 0..N-1, optional
        No (default 0): the first No predicted outputs are not penalized.
    output_weight : float or (ny,) array_like, >= 0, optional
        Square-root output weight λy, diagonal of Qy (default 1.0) [1/m].
    input_weight : float or (nu,) array_like, >= 0, optional
        Square-root input weight λu, diagonal of Qu (default 3e-5) [1/N]; for
        the incremental variant it weights ũ = u̇ [s/N] (the paper's Δλu).
    variant : {"absolute", "incremental"}, optional
        Absolute (eq. 14, state [y, ẏ]) or incremental (eqs. 18-22, state
        [y, ẏ, ÿ], input ũ, offset-free with an observer-estimated ÿ).
    linearization : {"difference", "tangent"}, optional
        Exact linearization by differences (eqs. 4-12, default) or tangent
        linearization with affine remainder (for comparison).
    discretization : {"series", "zoh"}, optional
        Truncated series (eq. 15, default) or exact ZOH.
    series_order : int >= 1, optional
        Series order K (default :data:`~gpcbench.control.discretize.DEFAULT_SERIES_ORDER`).
    kappa : float > 0, optional
        κ of the difference linearization (default 1e-8).

    Raises
    ------
    ConfigError
        (a ``ValueError``) naming the invalid argument and its allowed range.

    Notes
    -----
    Per sample (:meth:`step`): compose g(y) and the continuous model (eq. 14 or
    21-22) → linearize f with :func:`~gpcbench.control.linearize.difference_decomposition`
    → discretize (eq. 15) → F, G for rows No+1..N (eqs. 23-24) → square-root
    solve (eqs. 26-30) → apply the first move (receding horizon). Buffers, the
    G index table and the Qu block are allocated once here.
    """

    def __init__(
        self,
        model: ControllerModel,
        dt: float,
        *,
        prediction_horizon: int = 10,
        control_horizon: int | None = None,
        insensitivity_horizon: int = 0,
        output_weight: ArrayLike = 1.0,
        input_weight: ArrayLike = 3e-5,
        variant: str = "absolute",
        linearization: str = "difference",
        discretization: str = "series",
        series_order: int = DEFAULT_SERIES_ORDER,
        kappa: float = 1e-8,
    ) -> None:
        for attr in ("drift", "input_matrix", "to_actuator"):
            if not callable(getattr(model, attr, None)):
                raise ConfigError(f"model: expected a ControllerModel with a method {attr}()")
        ny = check_int("model.ny", getattr(model, "ny", None), 1)
        nu = check_int("model.nu", getattr(model, "nu", None), 1)
        check_dt(dt)
        N, No, Nu = _check_horizons(prediction_horizon, insensitivity_horizon, control_horizon)
        if variant not in VARIANTS:
            raise ConfigError(
                f"variant must be one of {', '.join(map(repr, VARIANTS))}, got {variant!r}"
            )
        if linearization not in LINEARIZATIONS:
            raise ConfigError(
                f"linearization must be one of {', '.join(map(repr, LINEARIZATIONS))}, "
                f"got {linearization!r}"
            )
        check_method(discretization, series_order, "discretization", "series_order")
        if isinstance(kappa, bool) or not (
            isinstance(kappa, int | float) and np.isfinite(kappa) and kappa > 0
        ):
            raise ConfigError(f"kappa must be a finite number > 0, got {kappa!r}")

        self.model = model
        self.dt = float(dt)
        self.ny, self.nu = ny, nu
        self.N, self.No, self.Nu = N, No, Nu
        self.variant = variant
        self.linearization = linearization
        self.discretization = discretization
        self.series_order = int(series_order)
        self.kappa = float(kappa)
        self.incremental = variant == "incremental"
        rows, cols = (N - No) * ny, Nu * nu
        self._qy = _expand_weight("output_weight", output_weight, rows, "ny", ny)
        self._qu = _expand_weight("input_weight", input_weight, cols, "nu", nu)

        # State layout: absolute [y, ẏ] (+ constant 1 for the tangent remainder),
        # incremental [y, ẏ, ÿ].
        self._affine = linearization == "tangent" and not self.incremental
        nx = 3 * ny if self.incremental else 2 * ny + int(self._affine)
        self.nx = nx
        self._acc = slice(2 * ny, 3 * ny) if self.incremental else slice(ny, 2 * ny)
        # Ac and Bc are views into the augmented [[Ac, Bc], [0, 0]] that both
        # discretization methods use; only the a1, a2, d and g blocks change.
        self._aug = np.zeros((nx + nu, nx + nu))
        self._Ac = self._aug[:nx, :nx]
        self._Bc = self._aug[:nx, nx:]
        self._Ac[:ny, ny : 2 * ny] = np.eye(ny)
        if self.incremental:
            self._Ac[ny : 2 * ny, 2 * ny :] = np.eye(ny)
            self._a1_cols = slice(ny, 2 * ny)
            self._a2_cols = slice(2 * ny, 3 * ny)
        else:
            self._a1_cols = slice(0, ny)
            self._a2_cols = slice(ny, 2 * ny)
        self._series = _SeriesEvaluator(nx, nu, self.series_order)
        self._drift = _evaluator(model.drift, ny, finite=False)
        # Batched drift (RobotModel.drift_batch): the whole velocity path of the
        # difference linearization in one call, M(y) factored once.
        batch = getattr(model, "drift_batch", None)
        self._drift_batch = batch if callable(batch) else None
        self._C = np.zeros((ny, nx))
        self._C[:, :ny] = np.eye(ny)
        self._x = np.zeros(nx)
        if self._affine:
            self._x[-1] = 1.0
        self._predictor = _Predictor(N, No, Nu, self.incremental, nx, ny, nu)
        self._solver = _SquareRootSolver(rows, cols, self._qy, self._qu)
        self._u_prev = np.zeros(nu)
        #: Number of samples solved with the minimum-norm fallback (singular R1).
        self.fallback_count = 0

    def reset(self, u0: ArrayLike | None = None) -> None:
        """Reset the input integrator of the incremental variant.

        Parameters
        ----------
        u0 : (nu,) array_like, optional
            GPC input u(k-1) before the first step [N] (default zeros). Ignored
            by the absolute variant except as the value of :attr:`u_prev`.
        """
        self._u_prev = np.zeros(self.nu) if u0 is None else check_array("u0", u0, (self.nu,)).copy()
        self.fallback_count = 0

    @property
    def u_prev(self) -> Array:
        """(nu,) ndarray: the GPC input applied at the previous sample (copy)."""
        return self._u_prev.copy()

    def step(self, x_hat: ArrayLike, w_preview: ArrayLike) -> GPCStep:
        """Compute the control action for one sample.

        Parameters
        ----------
        x_hat : (3·ny,) array_like
            Estimated state [y, ẏ, ÿ] [m, m/s, m/s²] (e.g. from
            :class:`~gpcbench.control.observer.KalmanObserver`). The absolute variant
            uses the first 2·ny entries and also accepts a (2·ny,) vector.
        w_preview : (N, ny) array_like
            References w(k+1), ..., w(k+N) [m, rad]; rows No..N-1 enter the
            criterion.

        Returns
        -------
        GPCStep
            Actuator command, applied input, increment, cost, stage times and
            predicted outputs.

        Raises
        ------
        ConfigError
            (a ``ValueError``) for wrong shapes or non-finite inputs.
        SimulationError
            (a ``RuntimeError``) if the model produced a non-finite solution.
        """
        ny, nu = self.ny, self.nu
        xa = np.asarray(x_hat, dtype=float)
        if xa.shape != (3 * ny,) and (self.incremental or xa.shape != (2 * ny,)):
            alt = "" if self.incremental else f" or ({2 * ny},)"
            raise ConfigError(f"x_hat: expected shape ({3 * ny},){alt}, got {xa.shape}")
        if not all(map(math.isfinite, xa.tolist())):
            raise ConfigError("x_hat must be finite (no NaN or inf)")
        w_all = check_array("w_preview", w_preview, (self.N, ny))
        y = xa[:ny].copy()
        ydot = xa[ny : 2 * ny].copy()
        clock = time.perf_counter

        # Linearization of the drift at the current state (eqs. 4-12).
        t0 = clock()
        if self.linearization == "difference":
            if self._drift_batch is not None:
                a1, a2 = _difference_batched(self._drift_batch, self._drift, y, ydot, self.kappa)
            else:
                a1, a2 = _difference(self._drift, y, ydot, self.kappa)
            d = None
        else:
            a1, a2, d = tangent_linearization(self.model.drift, y, ydot)
        t1 = clock()

        # Model composition: g(y) and the continuous model (eq. 14 / 21-22).
        # Shape only: a non-finite g shows up as a non-finite cost below.
        g = check_array("model.input_matrix(y)", self.model.input_matrix(y), (ny, nu), finite=False)
        acc = self._acc
        Ac = self._Ac
        Ac[acc, self._a1_cols] = a1
        Ac[acc, self._a2_cols] = a2
        if self._affine:
            Ac[acc, -1] = d
        self._Bc[acc] = g
        x = self._x
        x[: 2 * ny] = xa[: 2 * ny]
        if self.incremental:
            x[2 * ny :] = xa[2 * ny : 3 * ny]
        t2 = clock()

        # Discretization (eq. 15).
        if self.discretization == "series":
            A, B = self._series.run(self._aug, self.dt)
        else:
            E = scipy.linalg.expm(self._aug * self.dt)
            A, B = E[: self.nx, : self.nx], E[: self.nx, self.nx :]
        t3 = clock()

        # Prediction matrices, rows No+1..N (eqs. 23-24).
        F, G = self._predictor.build(A, B, self._C)
        t4 = clock()

        # Square-root solve (eqs. 26-30).
        U, cost, fallback = self._solver.solve(F, G, x, w_all[self.No :].reshape(-1))
        t5 = clock()
        if fallback:
            self.fallback_count += 1
        if not math.isfinite(cost):
            raise SimulationError("GPC solve produced a non-finite cost; check the model")

        if self.incremental:
            du = U[:nu].copy()
            u = self._u_prev + self.dt * du
        else:
            du = None
            u = U[:nu].copy()
        self._u_prev = u
        # ŷ = F x + G U; F x is the solver's free response of this sample.
        predicted = G.dot(U)
        predicted += self._solver.free
        actuator = np.asarray(self.model.to_actuator(u.copy(), y), dtype=float)
        return GPCStep(
            actuator=actuator,
            u=u.copy(),
            du=du,
            cost=cost,
            stage_times={
                "composition": t2 - t1,
                "linearization": t1 - t0,
                "discretization": t3 - t2,
                "prediction": t4 - t3,
                "solve": t5 - t4,
            },
            predicted=predicted.reshape(self.N - self.No, ny),
        )
