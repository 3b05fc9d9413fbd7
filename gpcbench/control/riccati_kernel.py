"""numba kernels of the square-root Riccati recursion (:mod:`~gpcbench.control.riccati`).

Imported only through :func:`gpcbench.control.riccati.kernel` (importing numba takes about
0.3 s); compiled with an on-disk cache. Plain loops over small arrays, no allocation.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

from numba import njit

from gpcbench.control.solve import RCOND_TOL

__all__ = ["OK", "gain_bound", "householder", "recursion"]

_F = TypeVar("_F", bound=Callable[..., Any])


def _compiled(f: _F) -> _F:
    """Numba nopython compile with the on-disk cache (numba's dispatcher, typed as `f`)."""
    return cast(_F, njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)(f))

#: Status of :func:`recursion`: solved / criterion too ill-conditioned for the regular solve
#: (the dense solve decides; see ``SquareRootSolver._well_posed``).
OK, ILL_POSED = 0, 1


@_compiled
def householder(S: Any, rows: int, cols: int) -> None:
    """Triangularize the leading `cols` columns of S[:rows] in place (Householder QR).

    Columns from `cols` on (here: the right-hand side) receive the same reflections.
    """
    total = S.shape[1]
    for j in range(cols):
        s = 0.0
        for i in range(j, rows):
            s += S[i, j] * S[i, j]
        if s == 0.0:
            continue
        alpha = math.sqrt(s)
        if S[j, j] > 0.0:
            alpha = -alpha
        v0 = S[j, j] - alpha
        vtv = s - S[j, j] * S[j, j] + v0 * v0
        for c in range(j + 1, total):
            dot = v0 * S[j, c]
            for i in range(j + 1, rows):
                dot += S[i, j] * S[i, c]
            f = 2.0 * dot / vtv
            S[j, c] -= f * v0
            for i in range(j + 1, rows):
                S[i, c] -= f * S[i, j]
        S[j, j] = alpha
        for i in range(j + 1, rows):
            S[i, j] = 0.0


@_compiled
def gain_bound(A: Any, B: Any, C: Any, qy_max2: float, No: int, Nu: int, last: int,
                blocking: bool, T: Any, H2: Any, S2: Any, Ssum: Any, tmp: Any) -> float:
    """‖Qy G‖_F² bound (qy_max² ‖G‖_F²) from the Markov parameters, without forming G."""
    nx, nu = B.shape
    ny = C.shape[0]
    T[:, :] = B
    Ssum[:, :] = 0.0
    for lag in range(last):
        h2 = 0.0
        s2 = 0.0
        for r in range(ny):
            for c in range(nu):
                h = 0.0
                for i in range(nx):
                    h += C[r, i] * T[i, c]
                Ssum[r, c] += h
                h2 += h * h
                s2 += Ssum[r, c] * Ssum[r, c]
        H2[lag] = h2
        S2[lag] = s2
        # T <- A T
        for c in range(nu):
            for i in range(nx):
                acc = 0.0
                for k in range(nx):
                    acc += A[i, k] * T[k, c]
                tmp[i] = acc
            for i in range(nx):
                T[i, c] = tmp[i]
    total = 0.0
    plain = Nu - 1 if blocking else Nu
    # Row block j (output j+1) and input block i with lag = j - i >= 0 take H_lag.
    for lag in range(last):
        lo = max(0, No - lag)
        hi = min(plain - 1, last - 1 - lag)
        if hi >= lo:
            total += (hi - lo + 1) * H2[lag]
    if blocking:  # the held last move collects S_{j-(Nu-1)} for j >= Nu-1
        for j in range(max(No, Nu - 1), last):
            total += S2[j - (Nu - 1)]
    return qy_max2 * total


@_compiled
def recursion(A: Any, B: Any, C: Any, x0: Any, w: Any, qy: Any, W: Any, No: int, Nu: int,
               last: int, blocking: bool, bound: Any, U: Any, pred: Any, S: Any, P: Any, p: Any,
               Ruu: Any, Rux: Any, ru: Any, xs: Any, xn: Any, T: Any, H2: Any, S2: Any,
               Ssum: Any) -> tuple[int, float]:
    """Backward square-root recursion and forward pass; see :class:`~gpcbench.control.riccati.RiccatiSolver`.

    Stage j (state x(j), move u(j)) minimizes ``‖W u‖² + ‖P x(j+1) − p‖² + [‖Qy (C x(j) −
    w(j))‖² if No < j <= last]`` over u for every x(j): one QR of the stacked
    ``[[W, 0, 0], [P B, P A, p], [0, Qy C, Qy w]]`` leaves ``[R_uu, R_ux, r_u]`` (the move
    as a function of the state) and the next ``[P, p]``; the leftover of the right-hand
    side is this stage's part of the cost. Absolute with Nu < N holds the last move: from
    j = Nu on, the state carries it ([x; u], ``[[A, B], [0, I]]``) and there is no move;
    incremental: no move after Nu. bound = (‖Qu‖_F², σmin(Qu), max(qy)²): see :func:`gain_bound`.
    """
    nx, nu = B.shape
    ny = C.shape[0]
    qu_norm2, qu_min = bound[0], bound[1]
    g2 = gain_bound(A, B, C, bound[2], No, Nu, last, blocking, T, H2, S2, Ssum, xn)
    if qu_min <= 0.0 or not g2 + qu_norm2 < (qu_min / RCOND_TOL) ** 2:
        return ILL_POSED, 0.0
    # Terminal cost-to-go V_last(x) = ‖Qy (C x(last) − w(last))‖².
    b = nx + nu if blocking and last >= Nu else nx
    P[:, :] = 0.0
    p[:] = 0.0
    for r in range(ny):
        for i in range(nx):
            P[r, i] = qy[r] * C[r, i]
        p[r] = qy[r] * w[(last - 1 - No) * ny + r]
    cost = 0.0
    for k in range(last - 1, -1, -1):
        aug_next = blocking and k + 1 >= Nu
        aug = blocking and k >= Nu
        m = nu if k < Nu else 0
        a = nx + nu if aug else nx
        out = k >= No + 1
        rows = m + b + (ny if out else 0)
        cols = m + a
        S[:rows, : cols + 1] = 0.0
        for i in range(m):
            for c in range(m):
                S[i, c] = W[i, c]
        # [P Bs, P As, p] with As, Bs the stage's maps (plain, entering the hold, held).
        for r in range(b):
            for c in range(nx):
                acc = 0.0
                for i in range(nx):
                    acc += P[r, i] * A[i, c]
                S[m + r, m + c] = acc
            for c in range(nu):
                acc = 0.0
                for i in range(nx):
                    acc += P[r, i] * B[i, c]
                if aug_next:
                    acc += P[r, nx + c]
                if m > 0:
                    S[m + r, c] = acc
                else:
                    if aug:
                        S[m + r, m + nx + c] = acc
            S[m + r, cols] = p[r]
        if out:
            base = (k - 1 - No) * ny
            for r in range(ny):
                for i in range(nx):
                    S[m + b + r, m + i] = qy[r] * C[r, i]
                S[m + b + r, cols] = qy[r] * w[base + r]
        householder(S, rows, cols)
        res = 0.0
        for i in range(cols, rows):
            res += S[i, cols] * S[i, cols]
        cost += res
        if m > 0:
            for i in range(nu):
                if abs(S[i, i]) == 0.0:
                    return ILL_POSED, 0.0
                for c in range(nu):
                    Ruu[k, i, c] = S[i, c]
                for c in range(nx):
                    Rux[k, i, c] = S[i, m + c]
                ru[k, i] = S[i, cols]
        P[:, :] = 0.0
        for r in range(a):
            for c in range(r, a):
                P[r, c] = S[m + r, m + c]
            p[r] = S[m + r, cols]
        b = a
    # Cost-to-go at the current state.
    for r in range(b):
        acc = -p[r]
        for c in range(b):
            acc += P[r, c] * x0[c]
        cost += acc * acc
    # Forward pass: u(k) = R_uu⁻¹ (r_u − R_ux x(k)), x(k+1) = A x(k) + B u(k).
    U[:] = 0.0
    xs[:nx] = x0
    for k in range(last):
        if k < Nu:
            for i in range(nu - 1, -1, -1):
                acc = ru[k, i]
                for c in range(nx):
                    acc -= Rux[k, i, c] * xs[c]
                for c in range(i + 1, nu):
                    acc -= Ruu[k, i, c] * U[k * nu + c]
                U[k * nu + i] = acc / Ruu[k, i, i]
            if blocking and k == Nu - 1:
                for c in range(nu):
                    xs[nx + c] = U[k * nu + c]
        for i in range(nx):
            acc = 0.0
            for c in range(nx):
                acc += A[i, c] * xs[c]
            if k < Nu:
                for c in range(nu):
                    acc += B[i, c] * U[k * nu + c]
            elif blocking:
                for c in range(nu):
                    acc += B[i, c] * xs[nx + c]
            xn[i] = acc
        xs[:nx] = xn
        if k + 1 >= No + 1:
            base = (k - No) * ny
            for r in range(ny):
                acc = 0.0
                for i in range(nx):
                    acc += C[r, i] * xs[i]
                pred[base + r] = acc
    return OK, cost
