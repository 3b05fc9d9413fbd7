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
result *is* the unconstrained solution. By default the same method runs compiled
(:mod:`~gpcbench.control.qp_kernel`, Givens updates of the factors, KKT-checked), then, if it
is not compiled or its answer fails the check, DAQP (:mod:`~gpcbench.control.ldp`, also
KKT-checked), then the numpy method here, the reference.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack

from gpcbench._validate import check_array, check_choice, check_int, check_real
from gpcbench.control.ldp import ACCEPT, STATIONARITY, DAQPLeastDistance, one_sided, two_sided, with_slack
from gpcbench.control.qp_compiled import REASONS, CompiledQP, kernel
from gpcbench.control.solve import SquareRootSolver, problem_arrays
from gpcbench.control.working_set import DEP_TOL, WorkingSet, dual_feasible_start, trsolve

__all__ = ["FEAS_TOL", "ActiveSetQP", "QPInfo", "solve_constrained", "solve_factored"]

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: A constraint row counts as satisfied when ``cᵢᵀ U − dᵢ <= FEAS_TOL · max(1, |dᵢ|)``.
FEAS_TOL = 1e-12
#: Largest violation (relative to max(1, |dᵢ|)) of any row in an answer called optimal.
ACCEPT_TOL = 1e-9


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
    engine : str
        Which solver produced the answer: ``"kernel"`` (the compiled method) or ``"daqp"``
        (both certified by a KKT check), or ``"goldfarb-idnani"`` (the numpy method).
    """

    active: IntArray
    multipliers: Array
    iterations: int
    status: str
    violated: int | None = None
    slack: float = 0.0
    engine: str = "goldfarb-idnani"


_dgeqrf = lapack.dgeqrf

_NO_ROWS: IntArray = np.zeros(0, np.intp)
_NO_VALUES: Array = np.zeros(0)
_NO_ROWS.setflags(write=False)
_NO_VALUES.setflags(write=False)


def _tolerance(d: Array) -> Array:
    """Feasibility tolerance of each row: FEAS_TOL · max(1, |dᵢ|)."""
    tol = np.abs(d)
    np.maximum(tol, 1.0, out=tol)
    tol *= FEAS_TOL
    return tol


class ActiveSetQP:
    """Goldfarb–Idnani dual active-set solver working on the triangular factor R1.

    Parameters
    ----------
    max_iter : int, optional
        Limit on active-set changes per solve (default None: 5 (M + m)); beyond it the
        solve reports ``"infeasible"`` (it has not been reached in the tests).
    engine : {"kernel", "daqp", "goldfarb-idnani"}, optional
        The first engine of the order kernel → DAQP → numpy: ``"kernel"`` (default) the
        compiled method (:mod:`~gpcbench.control.qp_compiled`), ``"daqp"`` DAQP on the
        least-distance form (:mod:`~gpcbench.control.ldp`), ``"goldfarb-idnani"`` only the
        numpy method below. An answer of the first two is taken only when it passes a KKT
        check; every solve handed on is counted in :attr:`fallbacks`, its reason in :attr:`reasons`.

    Notes
    -----
    The numpy method: a warm-start guess W goes through the equality problem on it
    (:class:`~gpcbench.control.working_set.WorkingSet`), dropping dependent rows and negative
    multipliers until the start is dual feasible. Each iteration takes the most violated row p
    (scaled by ‖cₚ‖), the step ``dz = A_W r − aₚ`` with ``R_NᵀR_N r = A_Wᵀ aₚ``; a full step
    adds p (A_W, R_N grow by one column), a partial step drops the row whose multiplier reaches
    zero first (one QR). Drift of the updates is removed by solving the set afresh.

    Examples
    --------
    >>> import numpy as np
    >>> R1 = np.asfortranarray(np.eye(2)); u_star = np.array([1.0, 2.0])
    >>> U, z, info = ActiveSetQP().solve(R1, u_star, np.array([[1.0, 1.0]]), np.array([1.0]))
    >>> U.round(12).tolist(), round(float(z @ z), 12), info.active.tolist(), info.multipliers.round(12).tolist()
    ([0.0, 1.0], 2.0, [0], [2.0])
    """

    def __init__(self, max_iter: int | None = None, engine: str = "kernel") -> None:
        self.max_iter = None if max_iter is None else check_int("max_iter", max_iter, 1)
        self.engine = check_choice("engine", engine, ("kernel", "daqp", "goldfarb-idnani"))
        #: Solves handed from the first engine to a later one; :attr:`reasons` counts why
        #: (``"kernel: not compiled"``, ``"kernel: kkt: stationarity"``, ``"daqp: not certified"``, ...).
        self.fallbacks = 0
        self.reasons: Counter[str] = Counter()
        self._daqp = DAQPLeastDistance()
        self._compiled = CompiledQP()
        self._norms_of: Array | None = None
        self._norms: Array = _NO_VALUES

    def solve(
        self,
        R1: Array,
        u_star: Array,
        C: Array,
        d: Array,
        warm: ArrayLike = (),
        pairs: tuple[IntArray, IntArray] | None = None,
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
        pairs : (plus, minus) index arrays, optional
            Rows with ``C[minus] == −C[plus]``, which DAQP takes as two-sided bounds
            ``−d[minus] <= C[plus] U <= d[plus]`` (half the rows to transform and factor).

        Returns
        -------
        U : (M,) ndarray
            The solution (u* itself when u* is feasible).
        z : (M,) ndarray
            R1 (U − u*); ``J(U) = ‖z‖² + c2²``.
        info : QPInfo
        """
        M, m = u_star.shape[0], d.shape[0]
        w = np.asarray(warm, dtype=np.intp).ravel()
        if w.size and (w.min() < 0 or w.max() >= m):
            w = w[(w >= 0) & (w < m)]
        if not w.size:
            viol = C.dot(u_star)
            viol -= d
            if not (viol > _tolerance(d)).any():
                return u_star, np.zeros(M), QPInfo(_NO_ROWS, _NO_VALUES, 0, "optimal")
        return self._engines(R1, u_star, *two_sided(C, d, pairs, u_star), pairs, w, C, d)

    def solve_pairs(
        self, R1: Array, u_star: Array, B: Array, hi: Array, lo: Array, y0: Array, pairs: tuple[IntArray, IntArray],
        warm: IntArray, C: Array | None = None,
    ) -> tuple[Array, Array, QPInfo]:
        """:meth:`solve` for rows already in two-sided form, ``lo ≤ B U ≤ hi``, with u* infeasible.

        The form of :func:`~gpcbench.control.ldp.two_sided` (``y0 = B u*``) as
        :meth:`DriveConstraints.solve <gpcbench.control.constrained.DriveConstraints.solve>`
        builds it; `warm` and the result's active rows index the one-sided rows ``C U ≤ d`` of
        :func:`~gpcbench.control.ldp.one_sided`; `C`, if given, is their matrix (e.g. cached).
        """
        return self._engines(R1, u_star, B, hi, lo, y0, pairs, warm, C, None)

    def _engines(
        self, R1: Array, u_star: Array, B: Array, hi: Array, lo: Array, y0: Array,
        pairs: tuple[IntArray, IntArray] | None, warm: IntArray, C: Array | None, d: Array | None,
    ) -> tuple[Array, Array, QPInfo]:
        """Kernel → DAQP → numpy Goldfarb–Idnani from :attr:`engine` on; `C`, `d` the one-sided rows if at hand."""
        if self.engine == "kernel":
            out = self._kernel(R1, u_star, B, hi, lo, y0, pairs, warm)
            if out is not None:
                return out
            self.fallbacks += 1
        if self.engine != "goldfarb-idnani":
            got = self._daqp.solve(R1, u_star, B, hi, lo, y0, FEAS_TOL, warm, pairs)
            if got is not None:
                return got[0], got[1], QPInfo(got[2], got[3], got[4], "optimal", engine="daqp")
            self.fallbacks += self.engine == "daqp"
            self.reasons["daqp: not certified"] += 1
        if C is None or d is None:  # the loop's rows (pairs given): their one-sided form
            C, d = one_sided(B, hi, lo, pairs, C)  # type: ignore[arg-type]
        return self._goldfarb_idnani(R1, u_star, C, d, warm)

    def _kernel(
        self, R1: Array, u_star: Array, B: Array, hi: Array, lo: Array, y0: Array,
        pairs: tuple[IntArray, IntArray] | None, warm: IntArray,
    ) -> tuple[Array, Array, QPInfo] | None:
        """Solve with the compiled method; None (reason counted) when it is not compiled or not certified."""
        if kernel() is None:
            self.reasons["kernel: not compiled"] += 1
            return None
        m = B.shape[0] if pairs is None else 2 * B.shape[0]
        U, z, rows, mult, its, status = self._compiled.solve(
            R1, u_star, B, hi, lo, y0, warm, pairs, (FEAS_TOL, ACCEPT * FEAS_TOL, DEP_TOL, STATIONARITY),
            self.max_iter or 5 * (u_star.shape[0] + m))
        if status != 0:
            self.reasons["kernel: " + REASONS[status]] += 1
            return None
        return U, z, QPInfo(rows, mult, its, "optimal", engine="kernel")

    def _goldfarb_idnani(
        self, R1: Array, u_star: Array, C: Array, d: Array, w: IntArray
    ) -> tuple[Array, Array, QPInfo]:
        """Run the dual method from the warm-start guess w (valid row indices)."""
        M, m = u_star.shape[0], d.shape[0]
        tol = _tolerance(d)
        max_iter = self.max_iter or 5 * (M + m)
        W = [i for i in dict.fromkeys(w.tolist()) if d[i] < math.inf]
        norms = self._row_norms(C)
        ws, iterations = dual_feasible_start(R1, u_star, C, d, tol, W)
        W, A, Rn, z, U, viol, res = ws.W, ws.A, ws.Rn, ws.z, ws.U, ws.viol, ws.res
        lam = ws.lam.tolist()
        status, violated = "optimal", None
        while True:
            # Violations no larger than the equality residual of the active rows are rounding
            # (e.g. a duplicate of an active row); the active rows themselves are equalities.
            over = viol - (np.maximum(tol, 2.0 * res) if res > 0.0 else tol)
            over[W] = 0.0
            if not (over > 0.0).any():
                break
            p = int((over / norms).argmax())
            ap = trsolve(R1, C[p], trans=1)
            vp = float(viol[p])
            lam_p = 0.0
            while True:  # partial steps until p is added
                iterations += 1
                if iterations > max_iter:
                    status, violated = "infeasible", p
                    break
                q = len(W)
                if q:
                    qa = trsolve(Rn, A.T.dot(ap), trans=1)
                    r = trsolve(Rn, qa)
                    dz = A.dot(r)
                    dz -= ap
                    r_list = r.tolist()
                else:
                    qa, dz, r_list = _NO_VALUES, -ap, []
                nd2 = float(dz.dot(dz))
                t2 = max(vp, 0.0) / nd2 if nd2 > DEP_TOL * DEP_TOL * float(ap.dot(ap)) else math.inf
                t1, k_drop = math.inf, -1
                if q:
                    r_tol = DEP_TOL * max(1.0, max(map(abs, r_list)))
                    for k, rk in enumerate(r_list):
                        if rk > r_tol and lam[k] < t1 * rk:
                            t1, k_drop = max(lam[k], 0.0) / rk, k
                if t1 == math.inf and t2 == math.inf:
                    status, violated = "infeasible", p
                    break
                t = min(t1, t2)
                z = z + t * dz
                lam = [lk - t * rk for lk, rk in zip(lam, r_list, strict=True)]
                lam_p += t
                vp -= t * nd2
                if t2 <= t1:  # full step: p joins; extend A_W and R_N by one column
                    A_new = np.empty((M, q + 1), order="F")
                    A_new[:, :q] = A
                    A_new[:, q] = ap
                    R_new = np.zeros((q + 1, q + 1), order="F")
                    R_new[:q, :q] = Rn
                    R_new[:q, q] = qa
                    R_new[q, q] = math.sqrt(nd2)
                    A, Rn = A_new, R_new
                    W = [*W, p]
                    lam.append(lam_p)
                    break
                W = W[:k_drop] + W[k_drop + 1 :]  # partial step: the row of k_drop leaves
                del lam[k_drop]
                A = np.delete(A, k_drop, axis=1)
                if W:
                    qr, _, _, _ = _dgeqrf(A)
                    Rn = np.asfortranarray(qr[: len(W)])
            U = u_star + trsolve(R1, z)
            if status != "optimal":
                W = [*W, p]
                lam.append(lam_p)
                break
            viol = C.dot(U)
            viol -= d
            resid = viol[W]
            if (np.abs(resid) > tol[W]).any():  # drift of the updates: solve the set afresh
                ws = WorkingSet(R1, u_star, C, d, tol, W)
                if ws.dependent >= 0:  # not after a full step (nd2 > 0); be safe
                    status, violated = "infeasible", p
                    break
                A, Rn, z, U, viol, res = ws.A, ws.Rn, ws.z, ws.U, ws.viol, ws.res
                lam = np.maximum(ws.lam, 0.0).tolist()
            else:
                res = float(np.abs(resid).max())
        if status == "optimal":
            # The rounding allowance above grows with the active rows' residual; on an
            # ill-conditioned working set that residual can be anything, so the answer is only
            # called optimal if every row holds to ACCEPT_TOL, whatever the allowance was
            # (viol is C U - d of this U: every update of U above updates it).
            excess = viol - ACCEPT_TOL * np.maximum(np.abs(d), 1.0)
            if (excess > 0.0).any():
                status, violated = "infeasible", int(excess.argmax())
        info = QPInfo(np.asarray(W, dtype=np.intp), 2.0 * np.asarray(lam, dtype=float), iterations, status,
                      violated)
        return U, z, info

    def prepare(self, m: int, M: int) -> None:
        """Allocate the DAQP workspace for m (two-sided) rows and M unknowns now (and load the kernel)."""
        if self.engine == "kernel":
            kernel()
        if self.engine != "goldfarb-idnani":
            self._daqp.prepare(m, M)

    def _row_norms(self, C: Array) -> Array:
        """‖cᵢ‖ (0 taken as 1) for the choice of the most violated row; kept while C is the same array.

        The norms only steer which violated row enters first, never the solution, so reusing
        them for the same array object (e.g. the cached rows of :class:`DriveConstraints`) is
        safe even if its contents changed.
        """
        if self._norms_of is not C:
            norms = np.sqrt(np.einsum("ij,ij->i", C, C))
            norms[norms == 0.0] = 1.0
            self._norms_of, self._norms = C, norms
        return self._norms


def solve_factored(
    qp: ActiveSetQP,
    solver: SquareRootSolver,
    u_star: Array,
    cost: float,
    C: Array,
    d: Array,
    warm: ArrayLike = (),
    soft_weight: float | None = None,
    pairs: tuple[IntArray, IntArray] | None = None,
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
        :func:`~gpcbench.control.ldp.with_slack`.
    pairs : (plus, minus) index arrays, optional
        Rows with ``C[minus] == −C[plus]`` (hard constraints only; see :meth:`ActiveSetQP.solve`).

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
        U, z, info = qp.solve(R1, u_star, C, d, warm, pairs)
        return U, cost + float(z.dot(z)), info
    R, us, Cs, ds = with_slack(R1, u_star, C, d, soft_weight)
    warm_s = np.append(np.asarray(warm, dtype=np.intp), C.shape[0])
    Us, z, info = qp.solve(R, us, Cs, ds, warm_s)
    keep = info.active < C.shape[0]
    info.slack = 0.0 if not keep.all() else max(float(Us[M]), 0.0)  # row −ε <= 0 active: ε = 0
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
    engine: str = "kernel",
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
    engine : {"kernel", "daqp", "goldfarb-idnani"}, optional
        The first engine of :class:`ActiveSetQP`'s order (default the compiled method).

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
    return solve_factored(ActiveSetQP(engine=engine), solver, u, cost, A_arr, b_arr, warm, weight)

