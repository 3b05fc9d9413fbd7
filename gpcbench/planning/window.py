"""The structured solve of one planning window, in time and memory linear in its length.

A shrinking-horizon solve (:mod:`gpcbench.planning.shrinking`) minimizes the terminal
criterion of paper eq. (31) over the r remaining moves of the model
``x(s+1) = A x(s) + B u(s)``::

    J(U) = ‖Qt (x(r) − t)‖² + ‖Qu U‖²,   subject to   C U <= d,

Qt = diag(`q_term`) on the nx terminal states, Qu = diag(qu) on the M = r·nu moves. The dense
square-root solve factors the (nx + M) × M matrix [Qt Γ; Qu] (Γ the nx × M terminal forced
response): O(M³) flops and O(M²) memory per solve, O(N⁴) for a plan. Here the problem is
solved in the subspace that holds its optimum instead. With V = Qu U, Ã = Qt Γ Qu⁻¹,
C̃ = C Qu⁻¹ and b = Qt (t − Aʳ x) it reads ``min ‖Ã V − b‖² + ‖V‖²`` s.t. ``C̃ V <= d``, and
stationarity gives ``V = −Ãᵀ (Ã V − b) − C̃ᵀ μ / 2``: the optimum lies in the span of the nx
columns of Ãᵀ and the rows C̃ₐ of the active constraints. With an orthonormal basis Z of that
span (a Householder QR of [Ãᵀ C̃ₛᵀ], M × (nx + s)) and V = Z y (‖V‖ = ‖y‖) the problem is the
same square-root QP in nx + s unknowns (:func:`~gpcbench.control.qp.solve_constrained`), the
same optimum to rounding: O(M (nx + s)²) per solve.

The constraint rows are kept in state form, ``c · x(step) <= bound``
(:class:`~gpcbench.planning.constraints.PlanRows`), and checked on the predicted trajectory;
only the rows the optimum violates enter the QP as rows over U (an outer active-set loop:
solve with the set S, add every row the solution violates, until none is), so the O(M) rows
of a long window cost O(M) each only when they matter. Drive-force rows are rows over U
already (:class:`~gpcbench.control.constrained.DriveConstraints`) and are checked as such.

Γ, the free response Aˢ x and the trajectory under U come from the Markov parameters
Θ_j = Aʲ B by doubling (log₂ r matrix products, each over a whole block), never from a
per-sample Python loop.

The module takes arrays and plain parameters (no config, I/O or plotting).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve_triangular
from scipy.linalg.lapack import dgeqrf, dormqr

from gpcbench._validate import check_array, check_int
from gpcbench.control.qp import FEAS_TOL, QPInfo, solve_constrained

__all__ = ["PlanWindow", "WindowResult", "row_keys"]

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

_EMPTY_ROWS = np.zeros(0, np.intp)


def row_keys(step: IntArray, kinds: IntArray, n_input: int, moves: int, start: int,
             tail: int = 0) -> NDArray[np.int64]:
    """Identity of every row of a solve across solves: (kind, absolute step) or (absolute move, row).

    Parameters
    ----------
    step : (q,) ndarray of int
        Step (1..r) of each state row.
    kinds : (q + p,) ndarray of int >= −2
        Kind of every row (obstacle index, or the negative WORKSPACE / DRIVES codes).
    n_input : int
        Number p of input rows; the first p − `tail` are move-major, the same number for every move.
    moves : int
        Number of moves r of the solve.
    start : int
        Absolute sample of the solve's step 0.
    tail : int, optional
        Number of input rows after the moves' rows that belong to no move (the rate rows into the
        hold at the end of the plan, the same rows in every solve).

    Returns
    -------
    (q + p,) ndarray of int64
        State rows ``(kind + 3)·2³² + start + step`` (>= 2³²), input rows ``start·(p'/r) + row``
        (p' = p − tail; < 2³² − tail), the tail rows ``2³² − tail + k``: a row of the previous
        solve and the row of the same kind at the same absolute step (or on the same absolute
        move, or the same tail row) share a key.

    Examples
    --------
    >>> row_keys(np.array([1, 2]), np.array([0, 0, -2, -2]), 2, 1, 5).tolist()
    [12884901894, 12884901895, 10, 11]
    >>> row_keys(np.zeros(0, np.intp), np.array([-2, -2, -2, -2]), 4, 1, 5, tail=2).tolist()
    [10, 11, 4294967294, 4294967295]
    """
    q, per = step.size, n_input - tail
    keys = np.empty(q + n_input, np.int64)
    keys[:q] = (kinds[:q].astype(np.int64) + 3) * 2**32 + start + step
    keys[q : q + per] = start * (per // max(moves, 1)) + np.arange(per)
    keys[q + per :] = 2**32 - tail + np.arange(tail)
    return keys


@dataclass
class WindowResult:
    """The optimum of one window (:meth:`PlanWindow.solve`).

    Attributes
    ----------
    U : (r·nu,) ndarray
        The moves u(0), ..., u(r−1), stacked [N] (incremental: [N/s]).
    cost : float
        J(U).
    X : (r + 1, nx) ndarray
        Predicted states x(0), ..., x(r) under U.
    info : QPInfo
        ``active`` and ``violated`` index the rows as :class:`~gpcbench.planning.constraints.PlanRows`
        orders them (state rows, then input rows); ``iterations`` counts the QP solves of the
        outer loop (0: the unconstrained optimum is feasible).
    """

    U: Array
    cost: float
    X: Array
    info: QPInfo


class PlanWindow:
    """The remaining motion of one planning solve: r moves from the state x.

    Parameters
    ----------
    A : (nx, nx) array_like
        Discrete state matrix of one sample.
    B : (nx, nu) array_like
        Discrete input matrix.
    x : (nx,) array_like
        State x(0).
    r : int >= 1
        Number of moves (the window ends at x(r)).
    q_term : (nx,) array_like >= 0
        Square-root weights of the terminal state.
    target : (nx,) array_like
        Terminal state t.
    qu : (nu,) or (r, nu) array_like > 0
        Square-root weight of every move: the same at every sample, or one row per move (e.g.
        the arrival taper of :func:`~gpcbench.planning.result.input_taper` times λu).

    Attributes
    ----------
    markov : (r, nx, nu) ndarray
        Θ_j = Aʲ B, j = 0..r−1.
    free : (r + 1, nx) ndarray
        Aˢ x, s = 0..r: the states without moves.

    Notes
    -----
    Memory O(r·nx·nu) besides the selected rows (M × (nx + s) for the basis Z).

    Examples
    --------
    A double integrator moved from rest at 0 to rest at 1 in 50 steps of 20 ms:

    >>> A = np.array([[1.0, 0.02], [0.0, 1.0]]); B = np.array([[2e-4], [0.02]])
    >>> win = PlanWindow(A, B, [0.0, 0.0], 50, [1.0, 10.0], [1.0, 0.0], [1e-8])
    >>> res = win.solve()
    >>> round(float(res.X[-1, 0]), 9), round(float(res.X[25, 0]), 3), res.info.status
    (1.0, 0.5, 'optimal')

    With a row ``x₀(s) <= 0.4`` at step 25 (state form: coefficient, step, bound):

    >>> res = win.solve(np.array([25]), np.array([[1.0, 0.0]]), np.array([0.4]))
    >>> round(float(res.X[25, 0]), 9), res.info.active.tolist()
    (0.4, [0])
    """

    def __init__(self, A: ArrayLike, B: ArrayLike, x: ArrayLike, r: int, q_term: ArrayLike,
                 target: ArrayLike, qu: ArrayLike) -> None:
        B_arr = check_array("B", B, (None, None))
        nx, nu = B_arr.shape
        A_arr = check_array("A", A, (nx, nx))
        x_arr = check_array("x", x, (nx,))
        self.r = r = check_int("r", r, 1)
        self.q_term = check_array("q_term", q_term, (nx,))
        self.target = check_array("target", target, (nx,))
        qu_arr = np.asarray(qu, dtype=float)
        self.qu = check_array("qu", qu, (r, nu) if qu_arr.ndim == 2 else (nu,))
        if not (self.qu > 0).all():
            raise ValueError(f"qu: expected weights > 0, got {self.qu.tolist()}")
        self.A, self.B, self.x = A_arr, B_arr, x_arr
        self.nx, self.nu, self.M = nx, nu, r * nu
        # Powers A^(2^k) for 2^k < r + 1, and Θ_j = A^j B, Aˢ x by doubling.
        self._powers = [A_arr]
        while 2 ** len(self._powers) <= r:
            self._powers.append(self._powers[-1] @ self._powers[-1])
        self.markov = np.empty((r, nx, nu))
        self.markov[0] = B_arr
        self.free = np.empty((r + 1, nx))
        self.free[0] = x_arr
        for k, P in enumerate(self._powers):
            lo = 2**k
            if lo < r:
                cnt = min(lo, r - lo)
                np.matmul(P, self.markov[:cnt], out=self.markov[lo : lo + cnt])
            cnt = min(lo, r + 1 - lo)
            np.matmul(self.free[:cnt], P.T, out=self.free[lo : lo + cnt])
        # Ã = Qt Γ Qu⁻¹ (nx, M): block i of Γ is Θ_{r−1−i}; b = Qt (t − Aʳ x).
        self._scale = 1.0 / (self.qu.reshape(-1) if self.qu.ndim == 2 else np.tile(self.qu, r))
        self._gamma = gamma = self.markov[::-1].transpose(1, 0, 2).reshape(nx, self.M)
        self._At = (self.q_term[:, None] * gamma) * self._scale[None, :]
        self._b = self.q_term * (self.target - self.free[r])

    def trajectory(self, U: Array) -> Array:
        """Return the states x(0), ..., x(r) under the stacked moves U, (r + 1, nx).

        A prefix scan by doubling: after pass k every x(s) holds the last 2^(k+1) moves.
        """
        X = np.empty((self.r + 1, self.nx))
        X[0] = self.x
        y = X[1:]
        np.matmul(U.reshape(self.r, self.nu), self.B.T, out=y)
        for k, P in enumerate(self._powers):
            lo = 2**k
            if lo >= self.r:
                break
            y[lo:] += y[: self.r - lo] @ P.T
        y += self.free[1:]
        return X

    def response(self, step: IntArray, coef: Array) -> tuple[Array, Array]:
        """Return the combinations ``coef[q] · x(step[q])`` as ``C U + c``: (C (q, M), c (q,)).

        c is the free part coef · Aˢ x, C the forced one. Move i acts on x(s) through
        Θ_{s−1−i}, which is block i + r − s of the terminal Γ: the row of step s is cᵀ Γ shifted
        left by r − s blocks (one product for all rows, then a gather). Steps 0..r; O(q·M).

        Examples
        --------
        >>> win = PlanWindow([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [1.0, 0.0], 3, [1.0, 1.0],
        ...                  [0.0, 0.0], [1.0])
        >>> C, c = win.response(np.array([2, 3]), np.array([[1.0, 0.0], [1.0, 0.0]]))
        >>> C.tolist(), c.tolist()
        ([[1.0, 0.0, 0.0], [2.0, 1.0, 0.0]], [1.0, 1.0])
        """
        q = step.size
        if q == 0:
            return np.zeros((0, self.M)), np.zeros(0)
        full = np.zeros((q, 2 * self.M))
        np.matmul(coef, self._gamma, out=full[:, : self.M])
        cols = np.arange(self.M)[None, :] + ((self.r - step) * self.nu)[:, None]
        return np.take_along_axis(full, cols, axis=1), np.einsum("qa,qa->q", coef, self.free[step])

    def input_rows(self, step: IntArray, coef: Array, bound: Array) -> tuple[Array, Array]:
        """Rows over U of the state rows ``coef[q] · x(step[q]) <= bound[q]``: (C (q, M), d (q,)).

        See :meth:`response`.
        """
        C, c = self.response(step, coef)
        return C, bound - c

    def _reduced(self, C: Array, d: Array, warm: IntArray) -> tuple[Array, float, QPInfo]:
        """Solve the QP with rows C U <= d in the span of Ãᵀ and the rows' C̃ᵀ (module notes).

        One Householder QR K = [Ãᵀ C̃ᵀ] = Z R (LAPACK geqrf, Z kept as its reflectors) gives
        Ã Z = R[:, :nx]ᵀ and C̃ Z = R[:, nx:]ᵀ; V = Z y is one application of the reflectors.
        """
        nx, M = self.nx, self.M
        s = C.shape[0]
        K = np.empty((M, nx + s), order="F")
        K[:, :nx] = self._At.T
        K[:, nx:] = (C * self._scale[None, :]).T
        qr, tau, _, fail = dgeqrf(K, lwork=max(1, 64 * (nx + s)), overwrite_a=1)
        k = min(M, nx + s)
        R = np.triu(qr[:k])
        G = R[:, :nx].T
        if s == 0:  # min ‖G y − b‖² + ‖y‖²: R-factor of [[G, b], [I, 0]], as the square-root solve
            S = np.zeros((nx + k, k + 1))
            S[:nx, :k], S[:nx, k], S[nx:, :k] = G, self._b, np.eye(k)
            T: Array = np.asarray(np.linalg.qr(S, mode="r"))
            y = solve_triangular(T[:k, :k], T[:k, k], check_finite=False)
            cost = float(T[k, k] ** 2) if T.shape[0] > k else 0.0
            info = QPInfo(_EMPTY_ROWS, np.zeros(0), 0, "optimal")
        else:
            y, cost, info = solve_constrained(np.zeros((nx, 1)), G, np.zeros(1), self._b, 1.0, 1.0,
                                              R[:, nx:].T, d, warm=warm)
        c = np.zeros((M, 1), order="F")
        c[:k, 0] = y
        V, _, fail2 = dormqr(b"L", b"N", qr[:, :k], tau, c, 64, overwrite_c=1)
        if fail or fail2:  # pragma: no cover - LAPACK argument errors only
            raise RuntimeError(f"LAPACK geqrf/ormqr failed ({fail}, {fail2})")
        return V[:, 0] * self._scale, cost, info

    def _subset(self, step: IntArray, coef: Array, bound: Array, C_in: Array, d_all: Array, chosen: IntArray,
                warm: IntArray) -> tuple[Array, float, QPInfo]:
        """Solve the QP with the rows `chosen` (state rows < q, then input rows) of :meth:`solve`."""
        q = step.size
        st, inp = chosen[chosen < q], chosen[chosen >= q] - q
        C = np.vstack([self.input_rows(step[st], coef[st], bound[st])[0], C_in[inp]])
        return self._reduced(C, d_all[chosen], warm)

    def solve(self, step: IntArray = _EMPTY_ROWS, coef: Array | None = None, bound: Array | None = None,
              C_in: Array | None = None, d_in: Array | None = None, warm: IntArray = _EMPTY_ROWS,
              near: IntArray = _EMPTY_ROWS) -> WindowResult:
        """Minimize J(U) subject to the state rows and the input rows ``C_in U <= d_in``.

        Parameters
        ----------
        step : (q,) ndarray of int in 1..r, optional
            Step of each state row.
        coef : (q, nx) ndarray, optional
            Coefficients of the state rows ``coef · x(step) <= bound``.
        bound : (q,) ndarray, optional
            Right-hand sides of the state rows.
        C_in : (p, M) ndarray, optional
            Rows over U (e.g. drive forces).
        d_in : (p,) ndarray, optional
            Their right-hand sides (``+inf`` switches a row off).
        warm : (w,) ndarray of int, optional
            Rows (state rows 0..q−1, then input rows) likely active, e.g. the previous solve's
            (:func:`row_keys`): taken into the QP from its first solve and as its initial active
            set, when the unconstrained optimum violates any row. Only the speed depends on it.
        near : (v,) ndarray of int, optional
            Rows that may become active (e.g. the neighbours of `warm` along the path): taken into
            the first QP with `warm`, but not into its initial active set.

        Returns
        -------
        WindowResult
            The optimum; ``info.status`` ``"infeasible"`` when the rows have no common point
            (``info.violated`` the row that could not be met).
        """
        coef = np.zeros((0, self.nx)) if coef is None else coef
        bound = np.zeros(0) if bound is None else bound
        C_in = np.zeros((0, self.M)) if C_in is None else C_in
        d_in = np.zeros(0) if d_in is None else d_in
        d_state = bound - np.einsum("qa,qa->q", coef, self.free[step])  # rows over U: C U <= d
        d_all = np.concatenate([d_state, d_in])
        tol = FEAS_TOL * np.maximum(np.abs(d_all), 1.0)
        # Rows in the QP and its active ones (sorted: state rows first). With a warm start the QP
        # starts from the previous solve's active rows, not from every row the unconstrained
        # optimum violates (along an obstacle: most rows, few of them active).
        active = np.unique(warm[d_all[warm] < np.inf])
        chosen = np.union1d(active, near[d_all[near] < np.inf]) if active.size else active
        solves = 0
        if chosen.size:
            U, cost, info = self._subset(step, coef, bound, C_in, d_all, chosen, np.searchsorted(chosen, active))
            solves, active = 1, chosen[info.active]
        else:
            U, cost, info = self._reduced(np.zeros((0, self.M)), np.zeros(0), _EMPTY_ROWS)
        while info.status == "optimal":
            X = self.trajectory(U)
            lhs = np.concatenate([np.einsum("qa,qa->q", coef, X[step] - self.free[step]), C_in @ U])
            # The check of the unconstrained optimum is exact, as the dense solve's; the others
            # take the QP's tolerance.
            over = lhs - d_all > (tol if solves else 0.0)
            over[chosen] = False
            if not over.any():
                break
            chosen = np.union1d(chosen, np.flatnonzero(over))
            if 2 * chosen.size > self.M:  # most moves constrained (tight drive limits): no subspace to gain
                chosen = np.flatnonzero(d_all < np.inf)
            U, cost, info = self._subset(step, coef, bound, C_in, d_all, chosen, np.searchsorted(chosen, active))
            solves += 1
            active = chosen[info.active]
        else:
            X = self.trajectory(U)
            if info.violated is not None:
                info.violated = int(chosen[info.violated])
        info.active, info.iterations = active, solves
        return WindowResult(U, float(cost), X, info)
