"""numba kernel of the dual active-set (Goldfarb–Idnani) solve of :mod:`~gpcbench.control.qp`.

Imported only through :func:`gpcbench.control.qp_compiled.kernel` (numba's import takes about
0.3 s); compiled with an on-disk cache. Plain loops over small arrays.

The problem is the least-distance form of the constrained square-root solve: with
``z = R1 (U − u*)``, minimize ``½‖z‖²`` subject to ``lo ≤ B U ≤ hi``, i.e. for row i on its
upper side ``aᵢᵀ z ≤ hiᵢ − y0ᵢ`` and on its lower side ``−aᵢᵀ z ≤ y0ᵢ − loᵢ`` with
``aᵢ = R1⁻ᵀ bᵢ`` (formed only for the rows that enter the active set) and ``y0 = B u*``.
The method of Goldfarb and Idnani (1983) with H = I: ``J`` (M, M) orthogonal and ``R``
(q, q) upper triangular with ``J[:, :q] R = N`` (the active normals), updated by Givens
rotations on each add and drop; GᵀG, R1ᵀR1 and the transform of every row are never formed.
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
    for i in range(M):
        U[i] += u_star[i]
    # (U[c] for c > i holds R1⁻¹ z until the loop above ends: u* is added afterwards.)


@_compiled
def _rows_at(B: Any, U: Any, y: Any) -> None:
    """Set y = B U."""
    for i in range(B.shape[0]):
        acc = 0.0
        for c in range(B.shape[1]):
            acc += B[i, c] * U[c]
        y[i] = acc


@_compiled
def _rotate(J: Any, j: int, k: int, c: float, s: float) -> None:
    """Columns j, k of J <- (c J_j + s J_k, −s J_j + c J_k)."""
    for i in range(J.shape[0]):
        a, b = J[i, j], J[i, k]
        J[i, j] = c * a + s * b
        J[i, k] = -s * a + c * b


@_compiled
def _add(J: Any, Rn: Any, An: Any, d: Any, n: Any, rows: Any, sides: Any, active: Any, q: int, p: int,
         side: int) -> int:
    """Row p (normal n, d = Jᵀ n) joins: rotate d[q+1:] to zero, R gets column d[:q+1]; returns q + 1."""
    M = J.shape[0]
    for j in range(M - 1, q, -1):
        a, b = d[j - 1], d[j]
        if b == 0.0:
            continue
        g = math.hypot(a, b)
        _rotate(J, j - 1, j, a / g, b / g)
        d[j - 1], d[j] = g, 0.0
    for k in range(q + 1):
        Rn[k, q] = d[k]
    for i in range(M):
        An[i, q] = n[i]
    rows[q], sides[q] = p, side
    active[p] = side
    return q + 1


@_compiled
def _drop(J: Any, Rn: Any, An: Any, lam: Any, rows: Any, sides: Any, active: Any, q: int, k_drop: int) -> int:
    """Active entry k_drop leaves; Givens rotations restore the triangle of R; returns q − 1."""
    M = J.shape[0]
    active[rows[k_drop]] = 0
    for k in range(k_drop, q - 1):
        for i in range(q):
            Rn[i, k] = Rn[i, k + 1]
        for i in range(M):
            An[i, k] = An[i, k + 1]
        lam[k] = lam[k + 1]
        rows[k], sides[k] = rows[k + 1], sides[k + 1]
    q -= 1
    for i in range(q + 1):
        Rn[i, q] = 0.0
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
        _rotate(J, j, j + 1, c, s)
    return q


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
def _refine(R1: Any, u_star: Any, B: Any, hi: Any, lo: Any, J: Any, Rn: Any, q: int, rows: Any, sides: Any,
            feas_tol: float, force: bool, z: Any, U: Any, y: Any, lam: Any, w: Any, t: Any) -> None:
    """Meet the active rows again after the drift of the updates (up to 3 corrections; `force`: >= 1).

    From z = 0 the first correction is the equality solution on the rows.
    The residual ``rₖ = sideₖ (boundₖ − yₖ)`` of the active rows is removed by the least-norm
    change ``δ = J₁ R⁻ᵀ r`` (``N = J₁ R``, so ``N (NᵀN)⁻¹ = J₁ R⁻ᵀ``); after a correction the
    multipliers are formed afresh from stationarity, ``λ = −R⁻¹ J₁ᵀ z``.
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
        for i in range(M):
            acc = 0.0
            for k in range(q):
                acc += J[i, k] * w[k]
            z[i] += acc
        _back(R1, z, u_star, U)
        _rows_at(B, U, y)
        for k in range(q):  # λ = −R⁻¹ J₁ᵀ z
            acc = 0.0
            for i in range(M):
                acc += J[i, k] * z[i]
            t[k] = acc
        for k in range(q - 1, -1, -1):
            acc = t[k]
            for c in range(k + 1, q):
                acc += Rn[k, c] * lam[c]  # (lam holds −R⁻¹ J₁ᵀ z for c > k)
            lam[k] = -acc / Rn[k, k]


@_compiled
def solve(R1: Any, u_star: Any, B: Any, hi: Any, lo: Any, y0: Any, warm: Any, feas_tol: float,
          accept_tol: float, dep_tol: float, stat_tol: float, max_iter: int, U: Any, z: Any,
          rows: Any, sides: Any, mult: Any) -> tuple[int, int, int]:
    """Minimize ``‖R1 (U − u*)‖²`` s.t. ``lo ≤ B U ≤ hi``; returns (status, q, iterations).

    `warm` holds the previous active rows as signed codes ``±(row + 1)`` (+: upper side): they
    start as equalities (dependent ones left out), and rows with negative multipliers leave one
    at a time (an iteration each), so the start is dual feasible. A row enters when it is violated by more than
    ``feas_tol · max(1, |bound|)`` (the most violated one, scaled by ‖bᵢ‖). On return, U, z
    (R1 (U − u*)) and the first q entries of rows, sides (+1 upper, −1 lower) and mult (the
    multipliers of ‖z‖², i.e. of the criterion J) describe the solution; status OK only when
    the KKT conditions hold: every row to ``accept_tol · max(1, |bound|)``, multipliers >= 0,
    the active rows met to the same tolerance, ``‖z + Σ λₖ nₖ‖ <= stat_tol · ‖z‖``.
    """
    M = u_star.shape[0]
    h = B.shape[0]
    J = np.zeros((M, M))
    for i in range(M):
        J[i, i] = 1.0
    Rn = np.zeros((M, M))
    lam = np.zeros(M + 1)
    An = np.zeros((M, M))  # column k: the active normal n_k = side_k · a_k
    d = np.empty(M)
    n = np.empty(M)
    r = np.empty(M)
    y = np.empty(h)
    norms = np.empty(h)
    active = np.zeros(h, dtype=np.int8)  # per row: 0, or the side it is active on
    for i in range(h):
        acc = 0.0
        for c in range(M):
            acc += B[i, c] * B[i, c]
        norms[i] = math.sqrt(acc) if acc > 0.0 else 1.0
    for i in range(M):
        z[i] = 0.0
        U[i] = u_star[i]
    for i in range(h):
        y[i] = y0[i]
    q = 0
    iterations = 0
    status = OK
    # Warm start: the guessed rows (independent ones, in order) as equalities, then the row with
    # the most negative multiplier dropped (one iteration each) until the start is dual feasible.
    for w in range(warm.shape[0]):
        i, side = abs(warm[w]) - 1, 1 if warm[w] > 0 else -1
        if i < 0 or i >= h or active[i] != 0 or not abs(hi[i] if side > 0 else lo[i]) < math.inf:
            continue
        nn = _normal(R1, B, i, side, n)
        for j in range(M):
            acc = 0.0
            for c in range(M):
                acc += J[c, j] * n[c]
            d[j] = acc
        d2 = 0.0
        for j in range(q, M):
            d2 += d[j] * d[j]
        if d2 > dep_tol * dep_tol * nn:
            q = _add(J, Rn, An, d, n, rows, sides, active, q, i, side)
    while q > 0:
        for i in range(M):
            z[i] = 0.0
            U[i] = u_star[i]
        for i in range(h):
            y[i] = y0[i]
        _refine(R1, u_star, B, hi, lo, J, Rn, q, rows, sides, feas_tol, True, z, U, y, lam, d, r)
        lam_max = 0.0
        for k in range(q):
            lam_max = max(lam_max, abs(lam[k]))
        k_drop, worst = -1, -dep_tol * lam_max
        for k in range(q):
            if lam[k] < worst:
                k_drop, worst = k, lam[k]
        if k_drop < 0:
            break
        q = _drop(J, Rn, An, lam, rows, sides, active, q, k_drop)
        iterations += 1
        if q == 0:
            for i in range(M):
                z[i] = 0.0
                U[i] = u_star[i]
            for i in range(h):
                y[i] = y0[i]
    while True:
        # The row to add: the most violated one.
        p, side, best = -1, 0, 0.0
        for i in range(h):
            if active[i] != 0:
                continue
            v = y[i] - hi[i]
            if v > feas_tol * max(1.0, abs(hi[i])) and v / norms[i] > best:
                p, side, best = i, 1, v / norms[i]
            v = lo[i] - y[i]
            if v > feas_tol * max(1.0, abs(lo[i])) and v / norms[i] > best:
                p, side, best = i, -1, v / norms[i]
        if p < 0:
            break
        nn = _normal(R1, B, p, side, n)
        if side > 0:
            cp = y[p] - hi[p]
        else:
            cp = lo[p] - y[p]
        lam_p = 0.0
        added = False
        while not added:
            iterations += 1
            if iterations > max_iter:
                status = MAX_ITER
                break
            # d = Jᵀ n; primal step −J₂ d₂ (‖d₂‖² per unit), dual step r = R⁻¹ d₁.
            for j in range(M):
                acc = 0.0
                for i in range(M):
                    acc += J[i, j] * n[i]
                d[j] = acc
            d2 = 0.0
            for j in range(q, M):
                d2 += d[j] * d[j]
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
            t2 = cp / d2 if d2 > dep_tol * dep_tol * nn else math.inf
            if t1 == math.inf and t2 == math.inf:
                status = INFEASIBLE
                break
            t = min(t1, t2)
            if t2 < math.inf:
                for i in range(M):
                    acc = 0.0
                    for j in range(q, M):
                        acc += J[i, j] * d[j]
                    z[i] -= t * acc
                cp -= t * d2
            for k in range(q):
                lam[k] -= t * r[k]
            lam_p += t
            if t2 <= t1:  # full step: p joins; rotate d[q+1:] to zero, R gets column d[:q+1]
                lam[q] = lam_p
                q = _add(J, Rn, An, d, n, rows, sides, active, q, p, side)
                added = True
            else:  # partial step: the row of k_drop leaves; restore the triangle
                q = _drop(J, Rn, An, lam, rows, sides, active, q, k_drop)
        if status != OK:
            break
        _back(R1, z, u_star, U)
        _rows_at(B, U, y)
    if status == OK:
        _refine(R1, u_star, B, hi, lo, J, Rn, q, rows, sides, feas_tol, False, z, U, y, lam, d, r)
    for k in range(q):
        mult[k] = 2.0 * max(lam[k], 0.0)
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
        i = rows[k]
        bound = hi[i] if sides[k] > 0 else lo[i]
        if abs(y[i] - bound) > accept_tol * max(1.0, abs(bound)):
            return SLACKNESS, q, iterations
        for c in range(M):
            r[c] += lam[k] * An[c, k]
    rr = 0.0
    for i in range(M):
        rr += r[i] * r[i]
    if rr > stat_tol * stat_tol * zz:
        return STATIONARITY, q, iterations
    return OK, q, iterations
