"""DAQP on the least-distance form of the constrained square-root problem, accepted only with a KKT check.

With ``z = R1 (U − u*)`` the constrained GPC problem is the least-distance problem
``min ‖z‖²`` s.t. ``(C R1⁻¹) z ≤ d − C u*`` (see :mod:`~gpcbench.control.qp`). DAQP
(Arnström, Bemporad, Axehill 2022, "A dual active-set solver for embedded quadratic
programming using recursive LDLᵀ updates", IEEE TAC 67(8)) is a dual active-set method in
C made for exactly this form: given H = I it needs neither a Cholesky factor of its own nor
GᵀG, so the square-root factor R1 stays the only factorization. One workspace is kept per
problem size and updated each sample; the previous sample's active set is its warm start.

DAQP works to its own tolerances (its primal tolerance on normalized rows), so its answer
is used only after checking the KKT conditions of *our* problem directly: primal
feasibility to the tolerance of :class:`~gpcbench.control.qp.ActiveSetQP`, λ >= 0,
stationarity ``z + (C R1⁻¹)ᵀ λ = 0`` and complementarity. An answer that fails (or a
DAQP exit flag other than optimal) returns None and the caller solves with its own
Goldfarb–Idnani method; on the 500 random GPC problems of the tests this happens for ~4 %
(ill-conditioned or degenerate ones), in the closed loop of the shipped examples for none.
"""

from __future__ import annotations

import math

import daqp
import numpy as np
from numpy.typing import NDArray
from scipy.linalg import blas, lapack

__all__ = ["ACCEPT", "DAQPLeastDistance", "one_sided", "two_sided", "with_slack"]

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: DAQP's primal tolerance (its default 1e-6 is far above the 1e-9 N the limits must hold to).
PRIMAL_TOL = 1e-12
#: An answer is accepted when every row holds to ACCEPT times the caller's tolerance and the
#: stationarity residual is below STATIONARITY · ‖z‖.
ACCEPT = 10.0
STATIONARITY = 1e-10
#: DAQP's infinity: bounds at or above it are not constraints.
DAQP_INF = 1e30


class DAQPLeastDistance:
    """A DAQP workspace for one problem size, solving the least-distance form with a KKT check.

    Examples
    --------
    >>> import numpy as np
    >>> R1 = np.asfortranarray(np.eye(2)); u_star = np.array([1.0, 2.0]); C = np.array([[1.0, 1.0]])
    >>> U, z, active, mult, its = DAQPLeastDistance().solve(
    ...     R1, u_star, *two_sided(C, np.array([1.0]), None, u_star), 1e-12, np.zeros(0, int))
    >>> U.round(12).tolist(), active.tolist(), mult.round(12).tolist()
    ([0.0, 1.0], [0], [2.0])
    """

    def __init__(self) -> None:
        self._model: daqp.Model | None = None
        self._shape: tuple[int, int] = (-1, -1)
        self._pairs_of: tuple[IntArray, IntArray] | None = None
        self._pair_cache: tuple[IntArray, NDArray[np.intc], IntArray] = (
            np.zeros(0, np.intp), np.zeros(0, np.intc), np.zeros(0, np.intp))

    @staticmethod
    def _setup(A: Array, upper: Array, lower: Array, sense: NDArray[np.intc]) -> daqp.Model:
        """Make a workspace for ``min ½‖z‖²`` s.t. ``lower <= A z <= upper``."""
        M = A.shape[1]
        model = daqp.Model()
        settings = model.settings
        settings["primal_tol"] = PRIMAL_TOL
        model.settings = settings
        model.setup(np.eye(M), np.zeros(M), A, upper, lower, sense)
        return model

    def prepare(self, m: int, M: int) -> None:
        """Allocate the workspace for m (two-sided) rows and M unknowns now, not in the first solve.

        The first setup of a workspace allocates (milliseconds on a loaded machine); a
        controller calls this when it is built so that its first constrained sample does not.
        """
        A = np.asfortranarray(np.eye(m, M) + 1.0)
        self._model = self._setup(A, np.ones(m), -np.ones(m), np.zeros(m, dtype=np.intc))
        self._shape = (m, M)

    def _pair_index(self, pairs: tuple[IntArray, IntArray]) -> tuple[IntArray, NDArray[np.intc], IntArray]:
        """Per row of C its pair and DAQP flag (1 plus, 3 minus); the rows of [plus, minus]. Cached."""
        if self._pairs_of is not pairs:
            plus, minus = pairs
            both = np.concatenate([plus, minus])
            pair_of = np.zeros(int(both.max(initial=-1)) + 1, dtype=np.intp)
            side = np.zeros(pair_of.shape[0], dtype=np.intc)
            pair_of[plus] = pair_of[minus] = np.arange(plus.shape[0])
            side[plus], side[minus] = 1, 3
            self._pairs_of, self._pair_cache = pairs, (pair_of, side, both)
        return self._pair_cache

    def solve(
        self, R1: Array, u_star: Array, B: Array, hi: Array, lo: Array, y0: Array, feas_tol: float,
        warm: IntArray, pairs: tuple[IntArray, IntArray] | None = None,
    ) -> tuple[Array, Array, IntArray, Array, int] | None:
        """Minimize ``‖R1 (U − u*)‖²`` s.t. ``lo ≤ B U ≤ hi``; None when DAQP's answer is not certified.

        The rows are those of ``C U ≤ d`` in two-sided form (:func:`two_sided`): with `pairs`
        = (plus, minus), row p of B is ``C[plus[p]] = −C[minus[p]]``, ``hi = d[plus]``,
        ``lo = −d[minus]``; without, B = C, hi = d and lo = −inf.

        Parameters
        ----------
        R1 : (M, M) ndarray, Fortran order
            Upper-triangular factor (entries below the diagonal are ignored).
        u_star : (M,) ndarray
            Unconstrained optimum.
        B : (h, M) ndarray
            Constraint rows.
        hi, lo : (h,) ndarray
            Upper and lower bounds (``±inf``: none).
        y0 : (h,) ndarray
            ``B u*``.
        feas_tol : float
            A bound b counts as met to ``ACCEPT · feas_tol · max(1, |b|)``.
        warm : (k,) ndarray of int
            Rows of C to start DAQP's working set with.
        pairs : (plus, minus) index arrays, optional
            See above; every row of C is in one of them.

        Returns
        -------
        (U, z, active, multipliers, iterations) or None
            ``z = R1 (U − u*)``; `active` indexes rows of C; `multipliers` (of the criterion
            J, i.e. 2λ) of those rows; `iterations` as DAQP counts them.
        """
        h, M = B.shape
        hi = np.minimum(hi, DAQP_INF)
        lo = np.maximum(lo, -DAQP_INF)
        sense = np.zeros(h, dtype=np.intc)
        if pairs is None:
            sense[warm] = 1
        else:
            pair_of, side, both = self._pair_index(pairs)
            sense[pair_of[warm]] = side[warm]  # active at the upper bound (1) or the lower one (3)
        A = blas.dtrsm(1.0, R1, B, side=1)  # B R1⁻¹, (h, M): one triangular solve
        upper, lower = hi - y0, lo - y0
        model = self._model
        if model is None or self._shape != (h, M):
            model = self._model = self._setup(A, upper, lower, sense)
            self._shape = (h, M)
        else:
            model.update(A=A, bupper=upper, blower=lower, sense=sense)
        z, _, exitflag, info = model.solve()
        if exitflag != 1:
            return None
        x, ok = lapack.dtrtrs(R1, z)
        if ok != 0:
            return None
        U = u_star + x
        # KKT of our problem on the one-sided rows [B; −B] U <= [hi; −lo] (multipliers
        # [max(λ, 0); max(−λ, 0)]), each to ACCEPT · feas_tol · max(1, |bound|):
        y = B.dot(U)
        bound = np.concatenate((hi, -lo))
        gap = np.concatenate((y, -y))
        gap -= bound
        tol = np.abs(bound)
        np.maximum(tol, 1.0, out=tol)
        tol *= ACCEPT * feas_tol
        # primal feasibility of every row,
        if np.count_nonzero(gap > tol):  # (count_nonzero: a fraction of the cost of .any() here)
            return None
        # complementarity: every row with a multiplier > 0 is met with equality (no
        # multiplier of a lower bound of −inf, so dual feasibility of the one-sided rows too),
        lam = info["lam"]
        mu = np.concatenate((lam, -lam))
        act = (mu > 0.0).nonzero()[0]
        if np.count_nonzero(gap[act] < -tol[act]):
            return None
        # stationarity: z + (B R1⁻¹)ᵀ λ = 0.
        stationarity = A.T.dot(lam)
        stationarity += z
        if float(stationarity.dot(stationarity)) > (STATIONARITY * STATIONARITY) * float(z.dot(z)):
            return None
        rows = act if pairs is None else both[act]
        return U, z, rows, 2.0 * mu[act], int(info["iterations"])


def two_sided(
    C: Array, d: Array, pairs: tuple[IntArray, IntArray] | None, u_star: Array
) -> tuple[Array, Array, Array, Array]:
    """``C U ≤ d`` as ``lo ≤ B U ≤ hi`` (see :meth:`DAQPLeastDistance.solve`) and ``y0 = B u*``."""
    if pairs is None:
        B, hi, lo = C, d, np.full(d.shape[0], -np.inf)
    else:
        B, hi, lo = C[pairs[0]], d[pairs[0]], -d[pairs[1]]
    return B, hi, lo, B.dot(u_star)


def one_sided(
    B: Array, hi: Array, lo: Array, pairs: tuple[IntArray, IntArray], C: Array | None = None
) -> tuple[Array, Array]:
    """Write the two-sided ``lo ≤ B U ≤ hi`` as rows ``C U ≤ d`` (``C[plus] = B``, ``C[minus] = −B``).

    `C`, if given, is taken as that matrix (one formed before from the same B) and only d is made.
    """
    plus, minus = pairs
    if C is None:
        C = np.empty((plus.shape[0] + minus.shape[0], B.shape[1]))
        C[plus], C[minus] = B, -B
    d = np.empty(C.shape[0])
    d[plus], d[minus] = hi, -lo
    return C, d


def with_slack(R1: Array, u_star: Array, C: Array, d: Array, weight: float) -> tuple[Array, Array, Array, Array]:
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
