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

import daqp
import numpy as np
from numpy.typing import NDArray
from scipy.linalg import blas, lapack

__all__ = ["ACCEPT", "DAQPLeastDistance"]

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
    >>> R1 = np.asfortranarray(np.eye(2))
    >>> U, z, active, mult, its = DAQPLeastDistance().solve(
    ...     R1, np.array([1.0, 2.0]), np.array([[1.0, 1.0]]), np.array([1.0]), 1e-12, np.zeros(0, int))
    >>> U.round(12).tolist(), active.tolist(), mult.round(12).tolist()
    ([0.0, 1.0], [0], [2.0])
    """

    def __init__(self) -> None:
        self._model: daqp.Model | None = None
        self._shape: tuple[int, int, bool] = (-1, -1, False)
        self._pairs_of: tuple[IntArray, IntArray] | None = None
        self._cached: tuple[IntArray, IntArray, IntArray] = (np.zeros(0, np.intp),) * 3

    @staticmethod
    def _setup(A: Array, upper: Array, lower: Array | None, sense: NDArray[np.intc]) -> daqp.Model:
        """Make a workspace for ``min ½‖z‖²`` s.t. ``lower <= A z <= upper``."""
        M = A.shape[1]
        model = daqp.Model()
        settings = model.settings
        settings["primal_tol"] = PRIMAL_TOL
        model.settings = settings
        model.setup(np.eye(M), np.zeros(M), A, upper, lower, sense)
        return model

    def prepare(self, m: int, M: int, two_sided: bool) -> None:
        """Allocate the workspace for m rows and M unknowns now, not in the first solve.

        The first setup of a workspace allocates (milliseconds on a loaded machine); a
        controller calls this when it is built so that its first constrained sample does not.
        """
        A = np.asfortranarray(np.eye(m, M) + 1.0)
        lower = -np.ones(m) if two_sided else None
        self._model, self._shape = self._setup(A, np.ones(m), lower, np.zeros(m, dtype=np.intc)), (m, M, two_sided)

    def _index(self, pairs: tuple[IntArray, IntArray]) -> tuple[IntArray, IntArray, IntArray]:
        """Plus rows, plus-then-minus rows, and each row's pair index (kept for the same `pairs`)."""
        if self._pairs_of is not pairs:
            plus, minus = pairs
            both = np.concatenate([plus, minus])
            inv = np.zeros(int(both.max()) + 1, dtype=np.intp)
            inv[plus] = inv[minus] = np.arange(plus.size)
            self._pairs_of, self._cached = pairs, (plus, both, inv)
        return self._cached

    def solve(
        self, R1: Array, u_star: Array, C: Array, d: Array, feas_tol: float, warm: IntArray,
        pairs: tuple[IntArray, IntArray] | None = None,
    ) -> tuple[Array, Array, IntArray, Array, int] | None:
        """Minimize ``‖R1 (U − u*)‖²`` s.t. ``C U ≤ d``; None when DAQP's answer is not certified.

        Parameters
        ----------
        R1 : (M, M) ndarray, Fortran order
            Upper-triangular factor (entries below the diagonal are ignored).
        u_star : (M,) ndarray
            Unconstrained optimum.
        C : (m, M) ndarray
            Constraint rows.
        d : (m,) ndarray
            Right-hand sides (``+inf``: no constraint).
        feas_tol : float
            Row i counts as met when ``cᵢᵀ U − dᵢ <= ACCEPT · feas_tol · max(1, |dᵢ|)``.
        warm : (k,) ndarray of int
            Rows to start DAQP's working set with.
        pairs : (plus, minus) index arrays, optional
            ``C[minus] == −C[plus]`` (e.g. the upper and lower force rows): DAQP gets each
            such row once with two bounds, ``−d[minus] <= C[plus] U <= d[plus]`` (half the
            rows to transform and factor). Every row of C must be in one of them.

        Returns
        -------
        (U, z, active, multipliers, iterations) or None
            ``z = R1 (U − u*)``; `active` indexes rows of C; `multipliers` (of the criterion
            J, i.e. 2λ) of those rows; `iterations` as DAQP counts them.
        """
        if pairs is None:
            B, hi, lo = C, d, None
            tol = np.abs(d)
        else:
            plus, both, inv = self._index(pairs)
            B, dd = C[plus], d[both]
            h = plus.size
            hi, lo = dd[:h], -dd[h:]
            tol = np.abs(dd)
        np.maximum(tol, 1.0, out=tol)
        tol *= ACCEPT * feas_tol
        m, M = B.shape
        A = blas.dtrsm(1.0, R1, B, side=1)  # B R1⁻¹, (m, M): one triangular solve
        y0 = B.dot(u_star)
        upper = hi - y0
        np.minimum(upper, DAQP_INF, out=upper)
        lower = None
        if lo is not None:
            lower = lo - y0
            np.maximum(lower, -DAQP_INF, out=lower)
        sense = np.zeros(m, dtype=np.intc)
        if warm.size:
            sense[warm if pairs is None else inv[warm]] = 1
        model = self._model
        if model is None or self._shape != (m, M, lower is not None):
            model = self._model = self._setup(A, upper, lower, sense)
            self._shape = (m, M, lower is not None)
        else:
            model.update(A=A, bupper=upper, blower=lower, sense=sense)
        z, _, exitflag, info = model.solve()
        lam = info["lam"]
        if exitflag != 1 or (pairs is None and lam.min() < 0.0):
            return None
        x, ok = lapack.dtrtrs(R1, z)
        U = u_star + x
        y = B.dot(U)
        # KKT of our problem. Primal feasibility on every row (and bound):
        over = y - hi
        if ok != 0 or (over - tol[:m]).max() > 0.0:
            return None
        if lo is not None:
            under = lo - y
            if (under - tol[m:]).max() > 0.0:
                return None
        # complementarity: the rows with λ != 0 are met with equality (to the tolerance),
        nz = lam.nonzero()[0]
        lam_nz = lam[nz]
        gap = over[nz] if lo is None else np.where(lam_nz > 0.0, over[nz], under[nz])
        if nz.size and (gap + tol[nz]).min() < 0.0:
            return None
        # stationarity: z + (B R1⁻¹)ᵀ λ = 0.
        stationarity = A.T.dot(lam)
        stationarity += z
        if float(stationarity.dot(stationarity)) > (STATIONARITY * STATIONARITY) * float(z.dot(z)):
            return None
        its = int(info["iterations"])
        if pairs is None:
            return U, z, nz, 2.0 * lam_nz, its
        return U, z, np.where(lam_nz > 0.0, plus[nz], pairs[1][nz]), 2.0 * np.abs(lam_nz), its
