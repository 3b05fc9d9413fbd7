"""Square-root solve of the quadratic GPC criterion by orthogonal-triangular decomposition.

Paper eqs. (25)-(30): ``min ‖Qy (F x + G u − w)‖² + ‖Qu u‖²`` as the over-determined
system ``[Qy G; Qu] u = [Qy (w − F x); 0]``, reduced by one Householder QR and solved by
back-substitution. :func:`solve_square_root` is the checked, one-call form;
:class:`SquareRootSolver` holds the LAPACK buffers of one size and set of weights so that a
controller solves every sample without allocating (it is what :func:`solve_square_root`
runs, too).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack

from gpcbench._validate import check_array, format_shape
from gpcbench.errors import DimensionError

__all__ = ["RCOND_TOL", "SquareRootSolver", "expand_weight", "solve_square_root"]

#: R1 is treated as numerically singular when LAPACK's estimate of its reciprocal
#: 1-norm condition number is below this; the solve then falls back to the
#: minimum-norm least-squares solution (see :func:`solve_square_root`).
RCOND_TOL = 1e-12

Array = NDArray[np.float64]


def expand_weight(name: str, q: Any, length: int, unit: str, unit_len: int | None = None) -> Array:
    """Diagonal of a square-root weight from a scalar or a vector.

    Parameters
    ----------
    name : str
        Argument name for the messages.
    q : float or array_like
        The weight, >= 0.
    length : int
        Length of the diagonal (rows or columns of the criterion).
    unit : str
        Name of the per-block length in the message (``"ny"`` or ``"nu"``).
    unit_len : int, optional
        Without it, a vector whose length divides `length` is tiled (one value per
        output/input, repeated per block). With it, only a scalar or a ``(unit_len,)``
        vector is accepted.

    Returns
    -------
    (length,) ndarray

    Raises
    ------
    DimensionError
        ``"qu: expected a scalar or (nu,) or (4,), got (3,)"``.
    ValueError
        For a negative, non-finite or non-numeric weight.

    Examples
    --------
    >>> expand_weight("qy", [1.0, 2.0], 4, "ny").tolist()
    [1.0, 2.0, 1.0, 2.0]
    """
    try:
        arr = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a number or a numeric vector, got {q!r}") from exc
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
        raise DimensionError(f"{name}: expected a scalar or {shapes}, got {format_shape(arr.shape)}")
    if not np.isfinite(vec).all() or (vec < 0).any():
        raise ValueError(f"{name} must be finite and >= 0, got {q!r}")
    return vec


class SquareRootSolver:
    """LAPACK square-root (QR) least squares for fixed sizes and weights.

    One Householder QR (``dgeqrf``) of the bordered matrix ``[A | b]`` with
    ``A = [Qy G; Qu]`` and ``b = [Qy (w - F x); 0]``: its triangular factor is
    ``[[R1, c1], [0, ±‖c2‖]]`` (paper eqs. 28-29), so ``Qᵀ b`` comes out of the
    same factorization and the cost is the square of one entry. Then one
    back-substitution (``dtrtrs``, eq. 30). LAPACK's unblocked QR skips the
    trailing zero rows of each Householder vector, which the diagonal Qu block
    provides, so this is cheaper than ``dgels`` (which adds norm scaling and a
    separate ``dormqr``) on these sizes, with the same arithmetic on A.

    Parameters
    ----------
    rows : int
        R, rows of F and G.
    cols : int
        M, columns of G (unknowns).
    qy : (R,) ndarray
        Diagonal of Qy (see :func:`expand_weight`).
    qu : (M,) or (M, M) ndarray
        Diagonal of Qu, or a full square-root weight matrix Qu (the penalty is ‖Qu U‖²;
        e.g. one that weights the internal force of a redundant robot less).
    """

    def __init__(self, rows: int, cols: int, qy: Array, qu: Array):
        self.R, self.M = rows, cols
        self.qy = qy
        self.qy_col = qy[:, None]
        self.unit_qy = bool(np.all(qy == 1.0))  # λy = 1 (the default): skip the products
        if qu.ndim == 2:  # σmin(Qu) and ‖Qu‖_F bound cond(R1) as for a diagonal
            self.lower = np.asfortranarray(qu)
            self.qu_min = float(np.linalg.svd(qu, compute_uv=False).min())
        else:
            self.lower = np.asfortranarray(np.diag(qu))
            self.qu_min = float(qu.min())
        self.qu_norm2 = float(np.sum(self.lower * self.lower))
        self.qy_max2 = float(qy.max()) ** 2
        # [[Qy G, Qy (w - F x)], [Qu, 0]] in Fortran order so dgeqrf works in place.
        self.stack = np.zeros((rows + cols, cols + 1), order="F")
        #: Free response F x of the last solve (the prediction reuses it).
        self.free = np.empty(rows)
        self._qr = self.stack
        # The blocks of the stack, as views made once (dgeqrf factors it in place).
        st = self.stack
        self._g_block, self._lower_block = st[:rows, :cols], st[rows:, :cols]
        self._rhs_top, self._rhs_bottom = st[:rows, cols], st[rows:, cols]
        self._lhs, self._rhs = st[:, :cols], st[:, cols:]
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
        """Minimize ``‖Qy (F x + G U − w)‖² + ‖Qu U‖²`` (no argument checks).

        Parameters
        ----------
        F : (R, nx) ndarray
            Free-response matrix.
        G : (R, M) ndarray
            Forced-response matrix.
        x : (nx,) ndarray
            State.
        w : (R,) ndarray
            Stacked reference.

        Returns
        -------
        U : (M,) ndarray
            The optimal sequence.
        cost : float
            The criterion at U.
        fallback : bool
            True when R1 was numerically singular and the minimum-norm solution was used.
        """
        R, M = self.R, self.M
        a = self.stack
        if self.unit_qy:
            self._g_block[...] = G
        else:
            np.multiply(self.qy_col, G, out=self._g_block)
        self._lower_block[...] = self.lower
        r_top = self._rhs_top
        F.dot(x, out=self.free)
        np.subtract(w, self.free, out=r_top)
        if not self.unit_qy:
            r_top *= self.qy
        self._rhs_bottom.fill(0.0)
        # Cheap sufficient test for a well-conditioned R1 (see _well_posed).
        well_posed = self._well_posed(G)
        qr, _, _, info = lapack.dgeqrf(a, lwork=self.lwork, overwrite_a=1)
        self._qr = qr
        if info == 0 and not well_posed:
            # dtrcon's wrapper needs the square block (it ignores a leading dimension > n).
            rcond, _ = lapack.dtrcon(np.asfortranarray(qr[:M, :M]), norm="1", uplo="U", diag="N")
            well_posed = rcond > RCOND_TOL
        if info == 0 and well_posed:
            # R1 u = c1 on the leading M rows (lda = R + M: no copy of R1). dgeqrf factors the
            # stack in place (qr is `a`), so its views made once are those of qr.
            lhs, rhs = (self._lhs, self._rhs) if qr is a else (qr[:, :M], qr[:, M:])
            sol, info = lapack.dtrtrs(lhs, rhs, lda=R + M)
            if info == 0:
                c2 = float(qr[M, M])
                return sol[:M, 0], c2 * c2, False
        return *self._min_norm(F, G, x, w), True

    def factor(self) -> Array:
        """Return R1 of the last :meth:`solve`, (M, M) in Fortran order.

        A copy; its strict lower triangle holds Householder data, which triangular solves
        ignore.
        """
        return np.asfortranarray(self._qr[: self.M, : self.M])

    def _min_norm(self, F: Array, G: Array, x: Array, w: Array) -> tuple[Array, float]:
        """Minimum-norm least-squares solution for a numerically singular R1."""
        a = np.vstack([self.qy_col * G, self.lower])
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
        Free-response matrix of :func:`~gpcbench.control.predict.prediction_matrices`, R = (N-No)·ny.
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
    DimensionError
        (a ``ValueError``) for inconsistent shapes: ``"x: expected (2,), got (3,)"``.
    ValueError
        For non-finite entries or negative weights.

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
    solver, F_arr, G_arr, x_arr, w_arr = problem_arrays(F, G, x, w, qy, qu)
    u, cost, _ = solver.solve(F_arr, G_arr, x_arr, w_arr)
    return u, cost


def problem_arrays(
    F: ArrayLike, G: ArrayLike, x: ArrayLike, w: ArrayLike, qy: ArrayLike, qu: ArrayLike
) -> tuple[SquareRootSolver, Array, Array, Array, Array]:
    """Check the arguments of a square-root GPC problem and make its solver.

    The one argument check of :func:`solve_square_root` and
    :func:`~gpcbench.control.qp.solve_constrained` (shapes as there; `w` may also be given
    as ((N-No), ny)).

    Returns
    -------
    solver : SquareRootSolver
        For R = (N-No)·ny rows and M = Nu·nu unknowns with the expanded weights.
    F, G, x, w : ndarray
        The arrays as float, `w` flattened to (R,).

    Raises
    ------
    DimensionError
        (a ``ValueError``) for shapes that do not fit together.
    ValueError
        For non-finite values or negative weights.
    """
    F_arr = check_array("F", F, (None, None))
    R, nx = F_arr.shape
    G_arr = check_array("G", G, (R, None))
    M = G_arr.shape[1]
    if R < 1 or M < 1:
        raise DimensionError(f"G: expected a non-empty (R, M) array, got {format_shape(G_arr.shape)}")
    x_arr = check_array("x", x, (nx,))
    w_arr = np.asarray(w, dtype=float)
    if w_arr.ndim == 2 and w_arr.size == R:
        w_arr = w_arr.reshape(-1)
    w_arr = check_array("w", w_arr, (R,))
    solver = SquareRootSolver(R, M, expand_weight("qy", qy, R, "ny"), expand_weight("qu", qu, M, "nu"))
    return solver, F_arr, G_arr, x_arr, w_arr
