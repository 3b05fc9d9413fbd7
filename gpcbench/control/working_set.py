"""The equality problem of a dual active-set method on a working set, from the factor R1.

Part of :mod:`~gpcbench.control.qp` (its Goldfarb–Idnani method): for rows W of ``C U ≤ d``
held as equalities, the least-distance point ``z = R1 (U − u*)`` and the multipliers, by
semi-normal equations on the QR factor of the normals with iterative refinement.
"""

from __future__ import annotations

from typing import cast

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

__all__ = ["DEP_TOL", "REFINE_STEPS", "WorkingSet", "dual_feasible_start", "trsolve"]

Array = NDArray[np.float64]

_dtrtrs, _dgeqrf, _dpotrs = lapack.dtrtrs, lapack.dgeqrf, lapack.dpotrs
_NO_VALUES: Array = np.zeros(0)
_NO_VALUES.setflags(write=False)

#: Iterative-refinement steps of the semi-normal equations at most (one suffices unless the
#: active normals are ill-conditioned).
REFINE_STEPS = 3
#: Relative size below which a step direction or a pivot counts as zero (linear dependence).
DEP_TOL = 1e-10


def trsolve(R: Array, b: Array, trans: int = 0) -> Array:
    """R⁻¹ b (trans=0) or R⁻ᵀ b (trans=1) with the upper triangle of the square F-order R."""
    x, info = _dtrtrs(R, b, lower=0, trans=trans)
    if info != 0:
        raise np.linalg.LinAlgError("constrained solve: the triangular factor R1 is singular")
    return cast(Array, x)


class WorkingSet:
    """The equality problem on a working set W: its normals, their triangular factor, z, U, λ.

    ``A_W = R1⁻ᵀ C_Wᵀ`` (one triangular solve), ``A_W = Q R_N`` (one QR; Q is never formed),
    then ``z = A_W ν`` with ``R_Nᵀ R_N ν = e_W`` (the minimum-norm z with ``A_Wᵀ z = e_W``),
    ``U = u* + R1⁻¹ z``, ``λ = −ν`` (the multipliers of ½‖z‖²). When the rows of W are not
    met to their tolerance `tol` steps of iterative refinement follow (up to :data:`REFINE_STEPS`;
    they correct the squared conditioning of the semi-normal equations). ``dependent`` is the first row of W
    whose normal lies (to :data:`DEP_TOL`) in the span of the earlier ones, or -1.
    """

    __slots__ = ("W", "A", "Rn", "lam", "z", "U", "viol", "res", "dependent")

    def __init__(self, R1: Array, u_star: Array, C: Array, d: Array, tol: Array, W: list[int]) -> None:
        self.W = W
        q, M = len(W), u_star.shape[0]
        if not q:
            self.A, self.Rn, self.lam, self.z, self.U = np.zeros((M, 0)), np.zeros((0, 0)), _NO_VALUES, \
                np.zeros(M), u_star
            self.viol, self.res, self.dependent = C.dot(u_star) - d, 0.0, -1
            return
        CW = C[W]
        A = trsolve(R1, CW.T, trans=1)
        qr, _, _, _ = _dgeqrf(A)
        k = min(q, M)
        diag = np.abs(qr.diagonal()[:k])
        small = np.flatnonzero(diag <= DEP_TOL * np.sqrt(np.einsum("ij,ij->j", A[:, :k], A[:, :k])))
        self.dependent = int(small[0]) if small.size else (M if q > M else -1)
        self.A = A
        if self.dependent >= 0:
            return
        Rn = self.Rn = np.asfortranarray(qr[:q])
        nu, _ = _dpotrs(Rn, d[W] - CW.dot(u_star))
        z = A.dot(nu)
        U = u_star + trsolve(R1, z)
        viol = C.dot(U)
        viol -= d
        res = viol[W]
        for _ in range(REFINE_STEPS):  # refine while the rows are not met: R_NᵀR_N δν = −res
            if not (np.abs(res) > tol[W]).any():
                break
            dnu, _ = _dpotrs(Rn, -res)
            nu += dnu
            dz = A.dot(dnu)
            z += dz
            U += trsolve(R1, dz)
            viol = C.dot(U)
            viol -= d
            res = viol[W]
        self.lam, self.z, self.U, self.viol = -nu, z, U, viol
        self.res = float(np.abs(res).max())



def dual_feasible_start(R1: Array, u_star: Array, C: Array, d: Array, tol: Array,
           W: list[int]) -> tuple[WorkingSet, int]:
    """Largest dual-feasible part of the guess W (independent rows, λ >= 0) and the drops."""
    drops = 0
    while True:
        ws = WorkingSet(R1, u_star, C, d, tol, W)
        if ws.dependent >= 0:
            W = W[: ws.dependent] + W[ws.dependent + 1 :]
            continue
        worst = int(ws.lam.argmin()) if W else -1
        if worst < 0 or ws.lam[worst] >= 0.0:
            return ws, drops
        W = W[:worst] + W[worst + 1 :]
        drops += 1
