"""numba kernel of the dual active-set (Goldfarb–Idnani) solve of :mod:`~gpcbench.control.qp`.

Imported only through :func:`gpcbench.control.qp_compiled.kernel` (numba's import takes about
0.3 s); compiled with an on-disk cache. Plain loops over small arrays.

The problem is the least-distance form of the constrained square-root solve: with
``z = R1 (U − u*)``, minimize ``½‖z‖²`` subject to ``lo ≤ B U ≤ hi``, i.e. for row i on its
upper side ``aᵢᵀ z ≤ hiᵢ − y0ᵢ`` and on its lower side ``−aᵢᵀ z ≤ y0ᵢ − loᵢ`` with
``aᵢ = R1⁻ᵀ bᵢ`` (formed only for the rows that enter the active set) and ``y0 = B u*``.
The method of Goldfarb and Idnani (1983) with H = I, on a thin factorization of the active
normals ``N = Qᵀ R`` (Q (q, M) orthonormal rows, R (q, q) upper triangular): an add extends
it by one Gram–Schmidt step (twice, for orthogonality), a drop restores the triangle with
Givens rotations, each O(M q); GᵀG, R1ᵀR1 and the transform of every row are never formed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np
from numba import njit

__all__ = ["DUAL", "INFEASIBLE", "MAX_ITER", "OK", "PRIMAL", "SLACKNESS", "STATIONARITY", "solve"]

_F = TypeVar("_F", bound=Callable[..., Any])


def _compiled(f: _F) -> _F:
    """Numba nopython compile with the on-disk cache (numba's dispatcher, typed as `f`)."""
    return cast(_F, njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)(f))


#: Status of :func:`solve`: optimal and KKT-checked / no common point of the rows / more
#: active-set changes than allowed / the KKT check failed on primal feasibility, dual
#: feasibility, complementarity or stationarity.
OK, INFEASIBLE, MAX_ITER, PRIMAL, DUAL, SLACKNESS, STATIONARITY = 0, 1, 2, 3, 4, 5, 6


@_compiled
def _back(R1: Any, z: Any, u_star: Any, U: Any) -> None:
    """Set U = u* + R1⁻¹ z (back substitution with the upper triangle)."""
    M = z.shape[0]
    for i in range(M - 1, -1, -1):
        acc = z[i]
        for c in range(i + 1, M):
            acc -= R1[i, c] * U[c]
        U[i] = acc / R1[i, i]
    for i in range(M):  # (U[c] for c > i held R1⁻¹ z during the loop above)
        U[i] += u_star[i]


@_compiled
def _rows_at(B: Any, U: Any, y: Any) -> None:
    """Set y = B U."""
    for i in range(B.shape[0]):
        acc = 0.0
        for c in range(B.shape[1]):
            acc += B[i, c] * U[c]
        y[i] = acc


@_compiled
def _normal(R1: Any, B: Any, p: int, side: int, n: Any) -> float:
    """Set n = side · R1⁻ᵀ b_p (forward substitution with R1ᵀ); returns ‖n‖²."""
    nn = 0.0
    for j in range(n.shape[0]):
        acc = side * B[p, j]
        for i in range(j):
            acc -= R1[i, j] * n[i]
        n[j] = acc / R1[j, j]
        nn += n[j] * n[j]
    return nn


@_compiled
def _project(Q: Any, q: int, n: Any, d: Any, res: Any) -> float:
    """Split n = Qᵀ d + res with res ⟂ rows of Q (Gram–Schmidt twice); returns ‖res‖²."""
    M = n.shape[0]
    for i in range(M):
        res[i] = n[i]
    for k in range(q):
        d[k] = 0.0
    for _ in range(2):
        for k in range(q):
            acc = 0.0
            for i in range(M):
                acc += Q[k, i] * res[i]
            d[k] += acc
            for i in range(M):
                res[i] -= acc * Q[k, i]
    acc = 0.0
    for i in range(M):
        acc += res[i] * res[i]
    return acc


@_compiled
def _add(Q: Any, Rn: Any, Nn: Any, d: Any, res: Any, d2: float, n: Any, rows: Any, sides: Any, active: Any,
         q: int, p: int, side: int) -> int:
    """Row p (normal n = Qᵀ d + res) joins: Q gets the row res/‖res‖, R the column (d, ‖res‖); returns q + 1."""
    g = math.sqrt(d2)
    for i in range(n.shape[0]):
        Q[q, i] = res[i] / g
        Nn[q, i] = n[i]
    for k in range(q):
        Rn[k, q] = d[k]
    Rn[q, q] = g
    rows[q], sides[q] = p, side
    active[p] = side
    return q + 1


@_compiled
def _drop(Q: Any, Rn: Any, Nn: Any, lam: Any, rows: Any, sides: Any, active: Any, q: int, k_drop: int) -> int:
    """Active entry k_drop leaves; Givens rotations of R's and Q's rows restore the triangle; returns q − 1."""
    M = Q.shape[1]
    active[rows[k_drop]] = 0
    for k in range(k_drop, q - 1):
        for i in range(k + 2):
            Rn[i, k] = Rn[i, k + 1]
        for i in range(M):
            Nn[k, i] = Nn[k + 1, i]
        lam[k] = lam[k + 1]
        rows[k], sides[k] = rows[k + 1], sides[k + 1]
    q -= 1
    for j in range(k_drop, q):
        a, b = Rn[j, j], Rn[j + 1, j]
        if b == 0.0:
            continue
        g = math.hypot(a, b)
        c, s = a / g, b / g
        for col in range(j, q):
            ra, rb = Rn[j, col], Rn[j + 1, col]
            Rn[j, col] = c * ra + s * rb
            Rn[j + 1, col] = -s * ra + c * rb
        Rn[j + 1, j] = 0.0
        for i in range(M):
            qa, qb = Q[j, i], Q[j + 1, i]
            Q[j, i] = c * qa + s * qb
            Q[j + 1, i] = -s * qa + c * qb
    return q


@_compiled
def _refine(R1: Any, u_star: Any, B: Any, hi: Any, lo: Any, Q: Any, Rn: Any, q: int, rows: Any, sides: Any,
            feas_tol: float, force: bool, z: Any, U: Any, y: Any, lam: Any, w: Any) -> None:
    """Meet the active rows again after the drift of the updates (up to 3 corrections; `force`: >= 1).

    The residual ``rₖ = sideₖ (boundₖ − yₖ)`` of the active rows is removed by the least-norm
    change ``δ = Qᵀ R⁻ᵀ r`` (``N = Qᵀ R``, so ``N (NᵀN)⁻¹ = Qᵀ R⁻ᵀ``); from z = 0 the first
    correction is the equality solution on the rows. After a correction the multipliers are
    formed afresh from stationarity, ``λ = −R⁻¹ Q z``.
    """
    M = z.shape[0]
    for step in range(3):
        worst = 0.0
        for k in range(q):
            i = rows[k]
            bound = hi[i] if sides[k] > 0 else lo[i]
            worst = max(worst, abs(y[i] - bound) / max(1.0, abs(bound)))
        if worst <= feas_tol and (step > 0 or not force):
            return
        for k in range(q):  # w = R⁻ᵀ r (forward substitution with Rᵀ)
            i = rows[k]
            bound = hi[i] if sides[k] > 0 else lo[i]
            acc = sides[k] * (bound - y[i])
            for j in range(k):
                acc -= Rn[j, k] * w[j]
            w[k] = acc / Rn[k, k]
        for k in range(q):
            for i in range(M):
                z[i] += w[k] * Q[k, i]
        _back(R1, z, u_star, U)
        _rows_at(B, U, y)
        for k in range(q - 1, -1, -1):  # λ = −R⁻¹ Q z
            acc = 0.0
            for i in range(M):
                acc += Q[k, i] * z[i]
            for c in range(k + 1, q):
                acc += Rn[k, c] * lam[c]  # (lam[c] holds −(R⁻¹ Q z)_c for c > k)
            lam[k] = -acc / Rn[k, k]


@_compiled
def solve(R1: Any, u_star: Any, B: Any, hi: Any, lo: Any, y0: Any, warm: Any, code_of: Any, row_of: Any,
          feas_tol: float, accept_tol: float, dep_tol: float, stat_tol: float, max_iter: int, U: Any, z: Any,
          rows: Any, mult: Any) -> tuple[int, int, int]:
    """Minimize ``‖R1 (U − u*)‖²`` s.t. ``lo ≤ B U ≤ hi``; returns (status, q, iterations).

    The rows are numbered as one-sided rows (those of ``C U ≤ d``): ``code_of[row] = ±(i + 1)``
    is row i of B on its upper (+) or lower (−) side, ``row_of[0 or 1, i]`` the one-sided row
    of row i of B on its upper or lower side. `warm` holds one-sided rows (the previous
    active set): they start as equalities (dependent ones left out), and the row with the
    most negative multiplier leaves, one at a time (an iteration each), until the start is
    dual feasible. A row enters when it is violated by more than ``feas_tol · max(1, |bound|)``
    (the most violated one, scaled by ‖bᵢ‖). On return, U, z (R1 (U − u*)) and the first q
    entries of rows (one-sided) and mult (the multipliers of the criterion J = ‖z‖² + c)
    describe the solution; status OK only when the KKT conditions hold: every row to
    ``accept_tol · max(1, |bound|)``, multipliers >= 0, the active rows met to the same
    tolerance, ``‖z + Σ λₖ nₖ‖ <= stat_tol · ‖z‖`` (λ of ½‖z‖²).
    """
    M = u_star.shape[0]
    h = B.shape[0]
    Q = np.empty((M, M))
    Rn = np.empty((M, M))
    Nn = np.empty((M, M))  # row k: the active normal n_k = side_k · R1⁻ᵀ b_k
    lam = np.zeros(M + 1)
    d = np.empty(M)
    n = np.empty(M)
    res = np.empty(M)
    r = np.empty(M)
    y = np.empty(h)
    act = np.empty(M, dtype=np.int64)  # active rows of B and their sides
    sides = np.empty(M, dtype=np.int64)
    active = np.zeros(h, dtype=np.int8)  # per row of B: 0, or the side it is active on
    for i in range(M):
        z[i] = 0.0
        U[i] = u_star[i]
    for i in range(h):
        y[i] = y0[i]
    q = 0
    iterations = 0
    status = OK
    # Warm start: the guessed rows as equalities, then negative multipliers dropped.
    for w in range(warm.shape[0]):
        if warm[w] < 0 or warm[w] >= code_of.shape[0] or q == M:
            continue
        code = code_of[warm[w]]
        i, side = abs(code) - 1, 1 if code > 0 else -1
        if active[i] != 0 or not abs(hi[i] if side > 0 else lo[i]) < math.inf:
            continue
        nn = _normal(R1, B, i, side, n)
        d2 = _project(Q, q, n, d, res)
        if d2 > dep_tol * dep_tol * nn:
            q = _add(Q, Rn, Nn, d, res, d2, n, act, sides, active, q, i, side)
    while q > 0:
        _refine(R1, u_star, B, hi, lo, Q, Rn, q, act, sides, feas_tol, True, z, U, y, lam, r)
        lam_max = 0.0
        for k in range(q):
            lam_max = max(lam_max, abs(lam[k]))
        k_drop, worst = -1, -dep_tol * lam_max
        for k in range(q):
            if lam[k] < worst:
                k_drop, worst = k, lam[k]
        if k_drop < 0:
            break
        q = _drop(Q, Rn, Nn, lam, act, sides, active, q, k_drop)
        iterations += 1
        for i in range(M):
            z[i] = 0.0
            U[i] = u_star[i]
        for i in range(h):
            y[i] = y0[i]
    while True:
        # The row to add: the most violated one (scaled by ‖bᵢ‖).
        p, side, best = -1, 0, 0.0
        for i in range(h):
            if active[i] != 0:
                continue
            v = y[i] - hi[i]
            if v > feas_tol * max(1.0, abs(hi[i])):
                nb = 0.0
                for c in range(M):
                    nb += B[i, c] * B[i, c]
                if v * v > best * nb:
                    p, side, best = i, 1, v * v / nb
            v = lo[i] - y[i]
            if v > feas_tol * max(1.0, abs(lo[i])):
                nb = 0.0
                for c in range(M):
                    nb += B[i, c] * B[i, c]
                if v * v > best * nb:
                    p, side, best = i, -1, v * v / nb
        if p < 0:
            break
        nn = _normal(R1, B, p, side, n)
        cp = y[p] - hi[p] if side > 0 else lo[p] - y[p]
        lam_p = 0.0
        added = False
        while not added:
            iterations += 1
            if iterations > max_iter:
                status = MAX_ITER
                break
            # n = Qᵀ d + res: primal step −res (‖res‖² per unit), dual step r = R⁻¹ d.
            d2 = _project(Q, q, n, d, res)
            for k in range(q - 1, -1, -1):
                acc = d[k]
                for c in range(k + 1, q):
                    acc -= Rn[k, c] * r[c]
                r[k] = acc / Rn[k, k]
            t1, k_drop = math.inf, -1
            r_max = 1.0
            for k in range(q):
                r_max = max(r_max, abs(r[k]))
            for k in range(q):
                if r[k] > dep_tol * r_max and lam[k] < t1 * r[k]:
                    t1, k_drop = max(lam[k], 0.0) / r[k], k
            full = d2 > dep_tol * dep_tol * nn and q < M
            t2 = cp / d2 if full else math.inf
            if t1 == math.inf and t2 == math.inf:
                status = INFEASIBLE
                break
            t = min(t1, t2)
            if full:
                for i in range(M):
                    z[i] -= t * res[i]
                cp -= t * d2
            for k in range(q):
                lam[k] -= t * r[k]
            lam_p += t
            if t2 <= t1:  # full step: p joins
                lam[q] = lam_p
                q = _add(Q, Rn, Nn, d, res, d2, n, act, sides, active, q, p, side)
                added = True
            else:  # partial step: the row of k_drop leaves
                q = _drop(Q, Rn, Nn, lam, act, sides, active, q, k_drop)
        if status != OK:
            break
        _back(R1, z, u_star, U)
        _rows_at(B, U, y)
    if status == OK:
        _refine(R1, u_star, B, hi, lo, Q, Rn, q, act, sides, feas_tol, False, z, U, y, lam, r)
    for k in range(q):
        mult[k] = 2.0 * max(lam[k], 0.0)
        rows[k] = row_of[0 if sides[k] > 0 else 1, act[k]]
    if status != OK:
        return status, q, iterations
    # The KKT conditions of the answer, from U itself (y = B U was formed from the final U).
    for i in range(h):
        if y[i] - hi[i] > accept_tol * max(1.0, abs(hi[i])) or lo[i] - y[i] > accept_tol * max(1.0, abs(lo[i])):
            return PRIMAL, q, iterations
    lam_max = 0.0
    for k in range(q):
        lam_max = max(lam_max, abs(lam[k]))
    zz = 0.0
    for i in range(M):
        zz += z[i] * z[i]
        r[i] = z[i]
    for k in range(q):
        if lam[k] < -dep_tol * lam_max:
            return DUAL, q, iterations
        i = act[k]
        bound = hi[i] if sides[k] > 0 else lo[i]
        if abs(y[i] - bound) > accept_tol * max(1.0, abs(bound)):
            return SLACKNESS, q, iterations
        for c in range(M):
            r[c] += lam[k] * Nn[k, c]
    rr = 0.0
    for i in range(M):
        rr += r[i] * r[i]
    if rr > stat_tol * stat_tol * zz:
        return STATIONARITY, q, iterations
    return OK, q, iterations
