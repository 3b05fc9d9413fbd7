"""Inequality-constrained square-root least squares: a dual active-set method on the factor R1.

The criterion of :mod:`~gpcbench.control.solve`, ``J(U) = ‖Qy (F x + G U − w)‖² + ‖Qu U‖²``,
is reduced by one QR to ``J = ‖R1 U − c1‖² + c2²`` (paper eqs. 26-29). With
``z = R1 (U − u*)``, ``u* = R1⁻¹ c1`` the unconstrained optimum, minimizing J subject to
``C U ≤ d`` is the least-distance problem ``min ‖z‖²`` s.t. ``aᵢᵀ z ≤ eᵢ`` with
``aᵢ = R1⁻ᵀ cᵢ`` and ``eᵢ = dᵢ − cᵢᵀ u*``. :class:`ActiveSetQP` solves it with the dual
method of Goldfarb and Idnani (1983): it starts at the unconstrained optimum (dual feasible),
adds the most violated constraint, and takes partial steps that drop constraints whose
multiplier would turn negative, so every iterate is the optimum of the constraints it holds.
Only triangular solves with R1 are needed (GᵀG is never formed), a warm start from a guessed
active set (the previous sample's) costs one small QR, and with no violated constraint the
result *is* the unconstrained solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack

from gpcbench._validate import check_array, check_int, check_real
from gpcbench.control.solve import SquareRootSolver, problem_arrays

__all__ = ["FEAS_TOL", "ActiveSetQP", "QPInfo", "solve_constrained", "solve_factored"]

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: A constraint row counts as satisfied when ``cᵢᵀ U − dᵢ <= FEAS_TOL · max(1, |dᵢ|)``.
FEAS_TOL = 1e-12
#: Relative size below which a step direction or a pivot counts as zero (linear dependence).
DEP_TOL = 1e-10


@dataclass
class QPInfo:
    """What :func:`solve_constrained` / :meth:`ActiveSetQP.solve` report.

    Attributes
    ----------
    active : (q,) ndarray of int
        Indices of the constraint rows active at the solution.
    multipliers : (q,) ndarray
        Lagrange multipliers μ >= 0 of the active rows for the criterion J (so that
        ``∇J + C_activeᵀ μ = 0``).
    iterations : int
        Active-set changes: the adds and drops of the dual method and the rows the warm start
        drops (a warm-start set taken as it is costs one QR and counts 0); 0 when the
        unconstrained optimum is feasible.
    status : str
        ``"optimal"``, or ``"infeasible"`` (the constraints have no common point; the returned
        U is the last iterate, feasible for the rows in `active` only).
    violated : int or None
        For ``"infeasible"``: the row that could not be met.
    slack : float
        Soft constraints only: the shared slack ε >= 0 [units of the rows, N].
    """

    active: IntArray
    multipliers: Array
    iterations: int
    status: str
    violated: int | None = None
    slack: float = 0.0


_NO_ROWS: IntArray = np.zeros(0, np.intp)
_NO_VALUES: Array = np.zeros(0)
_NO_ROWS.setflags(write=False)
_NO_VALUES.setflags(write=False)


def _trsolve(R: Array, b: Array, trans: int = 0) -> Array:
    """R⁻¹ b (trans=0) or R⁻ᵀ b (trans=1) with the upper triangle of the square F-order R."""
    x, info = lapack.dtrtrs(R, b, lower=0, trans=trans)
    if info != 0:
        raise np.linalg.LinAlgError("constrained solve: the triangular factor R1 is singular")
    return np.asarray(x, dtype=np.float64)


class _Normals:
    """The normals aᵢ = R1⁻ᵀ cᵢ of one solve (computed once per row) and the QR of a set of them."""

    def __init__(self, R1: Array, C: Array) -> None:
        self.R1, self.C = R1, C
        self.A = np.empty((R1.shape[0], C.shape[0]), order="F")  # column i: a_i once computed
        self.have = np.zeros(C.shape[0], dtype=bool)
        self.last: tuple[tuple[int, ...], Array, Array] | None = None

    def __call__(self, i: int) -> Array:
        if not self.have[i]:
            self.A[:, i] = _trsolve(self.R1, self.C[i], trans=1)
            self.have[i] = True
        return self.A[:, i]

    def prefetch(self, rows: list[int]) -> None:
        """Compute the missing normals of `rows` with one triangular solve."""
        todo = [i for i in rows if not self.have[i]]
        if todo:
            self.A[:, todo] = _trsolve(self.R1, np.asfortranarray(self.C[todo].T), trans=1)
            self.have[todo] = True

    def sizes(self, rows: list[int]) -> Array:
        """‖aᵢ‖ of `rows`."""
        self.prefetch(rows)
        N = self.A[:, rows]
        return np.asarray(np.sqrt(np.einsum("ij,ij->j", N, N)), dtype=np.float64)

    def qr(self, rows: list[int]) -> tuple[Array, Array]:
        """Q (M, q) and R_N (q, q, Fortran order; below the diagonal unused) of [a_rows]."""
        key = tuple(rows)
        if self.last is not None and self.last[0] == key:
            return self.last[1], self.last[2]
        self.prefetch(rows)
        qr, tau, _, _ = lapack.dgeqrf(np.asfortranarray(self.A[:, rows]), overwrite_a=1)
        Rn = qr[: len(rows)].copy(order="F")  # before dorgqr overwrites qr
        Q, _, _ = lapack.dorgqr(qr, tau, overwrite_a=1)
        self.last = (key, Q, Rn)
        return Q, Rn


class ActiveSetQP:
    """Goldfarb–Idnani dual active-set solver working on the triangular factor R1.

    Parameters
    ----------
    max_iter : int, optional
        Limit on active-set changes per solve (default None: 5 (M + m)); beyond it the
        solve reports ``"infeasible"`` (it has not been reached in the tests).

    Notes
    -----
    Each iteration: the most violated row p (violation scaled by ‖cₚ‖), the step
    ``dz = −(I − Q Qᵀ) aₚ`` in the null space of the active normals N = Q R_N, the
    multiplier change ``r = R_N⁻¹ Qᵀ aₚ``; a full step adds p, a partial step drops the
    active row whose multiplier reaches zero first. One LAPACK QR of N per working set (kept
    while the set does not change; N has at most M columns and the sets are small). After
    every add, U is re-solved on the working set (``z = Q R_N⁻ᵀ e_A``, one refinement step),
    which removes the drift of the updates.

    Examples
    --------
    >>> import numpy as np
    >>> R1 = np.asfortranarray(np.eye(2)); u_star = np.array([1.0, 2.0])
    >>> U, z, info = ActiveSetQP().solve(R1, u_star, np.array([[1.0, 1.0]]), np.array([1.0]))
    >>> U.round(12).tolist(), round(float(z @ z), 12), info.active.tolist(), info.multipliers.round(12).tolist()
    ([0.0, 1.0], 2.0, [0], [2.0])
    """

    def __init__(self, max_iter: int | None = None) -> None:
        self.max_iter = None if max_iter is None else check_int("max_iter", max_iter, 1)

    def solve(
        self,
        R1: Array,
        u_star: Array,
        C: Array,
        d: Array,
        warm: ArrayLike = (),
    ) -> tuple[Array, Array, QPInfo]:
        """Minimize ``‖R1 (U − u*)‖²`` subject to ``C U ≤ d`` (no argument checks).

        Parameters
        ----------
        R1 : (M, M) ndarray, Fortran order
            Upper-triangular factor (entries below the diagonal are ignored).
        u_star : (M,) ndarray
            Unconstrained optimum R1⁻¹ c1.
        C : (m, M) ndarray
            Constraint rows.
        d : (m,) ndarray
            Right-hand sides (``+inf`` for a row that is switched off).
        warm : sequence of int, optional
            Rows to try as the initial active set (the previous sample's).

        Returns
        -------
        U : (M,) ndarray
            The solution (u* itself when u* is feasible).
        z : (M,) ndarray
            R1 (U − u*); ``J(U) = ‖z‖² + c2²``.
        info : QPInfo
        """
        M = u_star.shape[0]
        scale = np.maximum(1.0, np.abs(d)) * FEAS_TOL
        norms = np.sqrt(np.einsum("ij,ij->i", C, C))
        norms[norms == 0.0] = 1.0
        viol = C.dot(u_star) - d
        warm_idx = [int(i) for i in np.asarray(warm, dtype=np.intp).ravel() if 0 <= i < len(d)]
        warm_idx = [i for i in dict.fromkeys(warm_idx) if math.isfinite(d[i])]
        zeros = np.zeros(M)
        if not warm_idx and not (viol > scale).any():
            return u_star, zeros, QPInfo(np.zeros(0, np.intp), np.zeros(0), 0, "optimal")
        e = d - C.dot(u_star)
        max_iter = self.max_iter or 5 * (M + len(d))
        normal = _Normals(R1, C)

        active, lam, iterations = self._warm_start(warm_idx, normal, e)
        z, U, res = self._resolve(active, normal, e, R1, u_star, C, d)
        status, violated = "optimal", None
        while True:
            viol = C.dot(U) - d
            # Violations no larger than the equality residual of the active rows are rounding
            # (e.g. a duplicate of an active row); the active rows themselves are equalities.
            over = viol > np.maximum(scale, 2.0 * res)
            over[active] = False
            if not over.any():
                break
            p = int(np.argmax(np.where(over, viol / norms, -np.inf)))
            ap = normal(p)
            lam_p = 0.0
            added = False
            while not added:
                iterations += 1
                if iterations > max_iter:
                    status, violated = "infeasible", p
                    break
                if active:
                    Q, Rn = normal.qr(active)
                    qa = Q.T.dot(ap)
                    r = _trsolve(Rn, qa)
                    dz = Q.dot(qa) - ap
                else:
                    r = np.zeros(0)
                    dz = -ap
                nd2 = float(dz.dot(dz))
                t2 = math.inf
                if nd2 > DEP_TOL * DEP_TOL * float(ap.dot(ap)):
                    t2 = max(float(ap.dot(z)) - e[p], 0.0) / nd2
                t1, k_drop = math.inf, -1
                if active:
                    r_list = r.tolist()
                    r_tol = DEP_TOL * max(1.0, max(map(abs, r_list)))
                    for k, rk in enumerate(r_list):
                        if rk > r_tol and lam[k] / rk < t1:
                            t1, k_drop = lam[k] / rk, k
                if not (math.isfinite(t1) or math.isfinite(t2)):
                    status, violated = "infeasible", p
                    break
                t = min(t1, t2)
                z = z + t * dz
                lam = [lk - t * rk for lk, rk in zip(lam, r.tolist(), strict=True)]
                lam_p += t
                if t2 <= t1:
                    active.append(p)
                    lam.append(lam_p)
                    added = True
                else:
                    del active[k_drop]
                    del lam[k_drop]
            if status != "optimal":
                U = u_star + _trsolve(R1, z)
                break
            # Re-solve exactly on the active set (removes the drift of the updates).
            z, U, res = self._resolve(active, normal, e, R1, u_star, C, d)
        mult = self._multipliers(active, normal, z)
        info = QPInfo(np.asarray(active, dtype=np.intp), 2.0 * mult, iterations, status, violated)
        return U, z, info

    def _resolve(self, active: list[int], normal: _Normals, e: Array, R1: Array, u_star: Array, C: Array,
                 d: Array) -> tuple[Array, Array, float]:
        """Solve the equality problem on the active rows, with one step of iterative refinement.

        ``z = Q R_N⁻ᵀ e_A`` (the minimum-norm z with aⱼᵀ z = eⱼ); returns z, U and the largest
        remaining residual |c_jᵀ U − d_j| over the active rows.
        """
        if not active:
            return np.zeros(u_star.shape[0]), u_star, 0.0
        Q, Rn = normal.qr(active)
        CA, dA = C[active], d[active]
        z = Q.dot(_trsolve(Rn, e[active], trans=1))
        U = u_star + _trsolve(R1, z)
        dz = Q.dot(_trsolve(Rn, dA - CA.dot(U), trans=1))
        z += dz
        U += _trsolve(R1, dz)
        return z, U, float(np.abs(CA.dot(U) - dA).max())

    @staticmethod
    def _multipliers(active: list[int], normal: _Normals, z: Array) -> Array:
        """λ of ½‖z‖² from z + N λ = 0 (λ = −N⁺ z)."""
        if not active:
            return np.zeros(0)
        Q, Rn = normal.qr(active)
        return -_trsolve(Rn, Q.T.dot(z))

    @staticmethod
    def _warm_start(warm: list[int], normal: _Normals, e: Array) -> tuple[list[int], list[float], int]:
        """Largest usable part of a guessed active set: independent rows, multipliers >= 0."""
        active = list(warm)
        iterations = 0
        normal.prefetch(active)
        while active:  # drop rows that depend on earlier ones (a tiny pivot of R_N)
            _, Rn = normal.qr(active)
            pivots = np.zeros(len(active))  # more rows than unknowns: the last ones depend
            diag = np.abs(np.diag(Rn))
            pivots[: diag.size] = diag
            dep = np.flatnonzero(pivots <= DEP_TOL * normal.sizes(active))
            if not dep.size:
                break
            del active[int(dep[0])]
        while active:
            _, Rf = normal.qr(active)
            lam = -_trsolve(Rf, _trsolve(Rf, e[active], trans=1))
            worst = int(np.argmin(lam))
            if lam[worst] >= 0.0:
                return active, lam.tolist(), iterations
            del active[worst]
            iterations += 1
        return active, [], iterations


def _extend_soft(R1: Array, u_star: Array, C: Array, d: Array, weight: float) -> tuple[Array, Array, Array, Array]:
    """Append the shared slack ε >= 0 with penalty ``weight·(ε + ε²)`` to the problem.

    ``weight·(ε² + ε) = weight·(ε + ½)² − weight/4``: one more diagonal entry √weight in the
    factor (block diagonal, the QR is untouched) with unconstrained optimum ε = −½; every
    finite row becomes ``cᵢᵀ U − ε ≤ dᵢ`` and a last row ``−ε ≤ 0`` is added. The linear
    part makes the penalty exact: while the multipliers of the hard problem sum to less than
    `weight`, the soft solution is the hard one.
    """
    M = R1.shape[0]
    R = np.zeros((M + 1, M + 1), order="F")
    R[:M, :M] = R1
    R[M, M] = math.sqrt(weight)
    m = C.shape[0]
    Cs = np.zeros((m + 1, M + 1))
    Cs[:m, :M] = C
    Cs[:m, M] = np.where(np.isfinite(d), -1.0, 0.0)
    Cs[m, M] = -1.0
    return R, np.append(u_star, -0.5), Cs, np.append(d, 0.0)


def solve_factored(
    qp: ActiveSetQP,
    solver: SquareRootSolver,
    u_star: Array,
    cost: float,
    C: Array,
    d: Array,
    warm: ArrayLike = (),
    soft_weight: float | None = None,
) -> tuple[Array, float, QPInfo]:
    """Constrained solve from the factor of the last :meth:`SquareRootSolver.solve`.

    Parameters
    ----------
    qp : ActiveSetQP
        The active-set solver.
    solver : SquareRootSolver
        Holds R1 of the last solve (:attr:`SquareRootSolver.factor`).
    u_star : (M,) ndarray
        That solve's (unconstrained) solution.
    cost : float
        Its criterion value c2².
    C : (m, M) ndarray
        Constraint rows.
    d : (m,) ndarray
        Right-hand sides (``+inf`` switches a row off).
    warm : sequence of int, optional
        Initial active-set guess.
    soft_weight : float > 0 or None, optional
        None: hard constraints. Else the slack penalty ``soft_weight·(ε + ε²)`` of
        :func:`_extend_soft`.

    Returns
    -------
    U : (M,) ndarray
    cost : float
        The minimized criterion (with the slack penalty for soft constraints).
    info : QPInfo
    """
    if not (C.dot(u_star) > d).any():  # the unconstrained optimum is feasible: it is the solution
        return u_star, cost, QPInfo(_NO_ROWS, _NO_VALUES, 0, "optimal")
    R1 = solver.factor()
    M = u_star.shape[0]
    if soft_weight is None:
        U, z, info = qp.solve(R1, u_star, C, d, warm)
        return U, cost + float(z.dot(z)), info
    R, us, Cs, ds = _extend_soft(R1, u_star, C, d, soft_weight)
    warm_s = np.append(np.asarray(warm, dtype=np.intp), C.shape[0])
    Us, z, info = qp.solve(R, us, Cs, ds, warm_s)
    keep = info.active < C.shape[0]
    info.slack = max(float(Us[M]), 0.0)
    info.active, info.multipliers = info.active[keep], info.multipliers[keep]
    return Us[:M].copy(), cost + float(z.dot(z)) - 0.25 * soft_weight, info


def solve_constrained(
    F: ArrayLike,
    G: ArrayLike,
    x: ArrayLike,
    w: ArrayLike,
    qy: ArrayLike,
    qu: ArrayLike,
    A_ineq: ArrayLike,
    b_ineq: ArrayLike,
    *,
    warm: ArrayLike = (),
    soft_weight: float | None = None,
) -> tuple[Array, float, QPInfo]:
    """Minimize criterion (17) subject to ``A_ineq @ u <= b_ineq``, square-root style.

    Parameters
    ----------
    F, G, x, w, qy, qu
        As in :func:`~gpcbench.control.solve.solve_square_root`: F (R, nx), G (R, M),
        x (nx,), w (R,) or (N-No, ny), weights as scalars or vectors.
    A_ineq : (m, M) array_like
        Constraint rows on the stacked sequence u (e.g. :meth:`DriveConstraints.build`).
    b_ineq : (m,) array_like
        Right-hand sides; ``+inf`` switches a row off, NaN and ``-inf`` are refused.
    warm : sequence of int, optional
        Rows to try as the initial active set (e.g. the previous sample's ``info.active``).
    soft_weight : float > 0, optional
        Make the rows soft: one shared slack ε >= 0 [units of the rows] is added with the
        exact penalty ``soft_weight·(ε + ε²)``, so an infeasible problem degrades instead of
        failing. Default None: hard constraints.

    Returns
    -------
    u : (M,) ndarray
        The optimal sequence; exactly ``solve_square_root``'s when no row is violated by it.
    cost : float
        The criterion at `u` (plus the slack penalty when soft).
    info : QPInfo
        ``active``, ``multipliers``, ``iterations``, ``status`` (``"optimal"`` or
        ``"infeasible"``), ``violated``, ``slack``.

    Raises
    ------
    DimensionError
        (a ``ValueError``) for inconsistent shapes.
    ValueError
        For non-finite data, negative weights, or a singular R1 (an input without weight and
        more inputs than outputs: the constrained problem needs Qu > 0).

    Notes
    -----
    One QR of ``[Qy G; Qu]`` as in :func:`solve_square_root`, then the dual active-set
    method of :class:`ActiveSetQP` on its triangular factor R1. Goldfarb, D., Idnani, A.
    (1983), "A numerically stable dual method for solving strictly convex quadratic
    programs", Math. Programming 27, 1-33.

    Examples
    --------
    >>> import numpy as np
    >>> F = np.zeros((2, 1)); G = np.eye(2)
    >>> u, cost, info = solve_constrained(F, G, [0.0], [1.0, 2.0], 1.0, 1.0, [[0.0, 1.0]], [0.5])
    >>> u.round(12).tolist(), round(cost, 12), info.active.tolist(), info.status
    ([0.5, 0.5], 3.0, [0], 'optimal')
    """
    solver, F_arr, G_arr, x_arr, w_arr = problem_arrays(F, G, x, w, qy, qu)
    M = G_arr.shape[1]
    A_arr = check_array("A_ineq", A_ineq, (None, M))
    b_arr = check_array("b_ineq", b_ineq, (A_arr.shape[0],), finite=False)
    if np.isnan(b_arr).any() or (b_arr == -np.inf).any():
        raise ValueError("b_ineq: expected finite values or +inf, got NaN or -inf")
    weight = None if soft_weight is None else check_real("soft_weight", soft_weight, lo=0.0, lo_open=True)
    u, cost, fallback = solver.solve(F_arr, G_arr, x_arr, w_arr)
    if fallback:
        raise ValueError("solve_constrained: R1 is singular; the constrained problem needs qu > 0 on every input")
    return solve_factored(ActiveSetQP(), solver, u, cost, A_arr, b_arr, warm, weight)

