"""The compiled dual active-set solve (:mod:`~gpcbench.control.qp_kernel`): loading and calling it.

Like the Riccati kernel (:mod:`~gpcbench.control.riccati`) it is compiled once into numba's
on-disk cache (``make install`` and ``make bench`` call :func:`compile_kernel`, 3-6 s) and
only loaded in a run: :func:`kernel` gives it when it is compiled or cached, else None, and
:class:`~gpcbench.control.qp.ActiveSetQP` then goes on with DAQP and its own numpy method.
"""

from __future__ import annotations

import importlib
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gpcbench.control.riccati import _load_cached

__all__ = ["REASONS", "CompiledQP", "compile_kernel", "kernel"]

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

_MODULE = "gpcbench.control.qp_kernel"
#: The loaded kernel module, False once it is known to be neither compiled nor cached.
_loaded: Any = None
#: Why a kernel answer was not taken, by its status (0 is an accepted answer).
REASONS = ("optimal", "infeasible", "iteration limit", "kkt: primal feasibility", "kkt: dual feasibility",
           "kkt: complementarity", "kkt: stationarity")
#: Status codes of :func:`~gpcbench.control.qp_kernel.solve` (OK, INFEASIBLE, ...).
OK = 0


def _sample_args() -> tuple[Any, ...]:
    """Arguments of the layouts :meth:`CompiledQP.solve` passes (for the compile signature)."""
    M, h = 2, 1
    f, i = np.zeros(M), np.zeros(h)
    return (np.asfortranarray(np.eye(M)), f, np.ones((h, M)), i, i, i, np.zeros(1, np.int64), 1.0, 1.0, 1.0,
            1.0, 1, f, f, np.zeros(M, np.int64), np.zeros(M, np.int64), f)


def _signature() -> tuple[Any, ...]:
    import numba

    typeof: Any = numba.typeof
    return tuple(typeof(a) for a in _sample_args())


def _cache_present() -> bool:
    """Whether numba's cache of the kernel may exist, without importing numba (a cheap no)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return True
    return any(Path(__file__).with_name("__pycache__").glob("qp_kernel.solve-*.nbi"))


def kernel() -> Any:
    """Return the compiled solve, or None when it is neither compiled nor in numba's cache.

    Loads the cache on the first call of a process; never compiles (:func:`compile_kernel` does).

    Returns
    -------
    callable or None
        ``qp_kernel.solve``, ready to run without compiling.

    Examples
    --------
    >>> _ = compile_kernel()   # seconds once per installation, then numba's cache
    >>> kernel() is not None
    True
    """
    global _loaded
    if _loaded is None:
        _loaded = False
        if _cache_present():
            mod = importlib.import_module(_MODULE)
            if _load_cached(mod.solve, _signature()):
                _loaded = mod
    return None if _loaded is False else _loaded.solve


def compile_kernel() -> float:
    """Compile the solve into numba's on-disk cache (or load it) and return the seconds.

    Returns
    -------
    float
        Wall time of the compile or of the cache load [s]; 0 when already loaded.

    Examples
    --------
    >>> compile_kernel() >= 0.0
    True
    """
    global _loaded
    t0 = time.perf_counter()
    if _loaded:
        return 0.0
    mod = importlib.import_module(_MODULE)
    mod.solve.compile(_signature())
    mod.solve.disable_compile()
    _loaded = mod
    return time.perf_counter() - t0


class CompiledQP:
    """Output buffers of the compiled solve for one problem size, and the call.

    Examples
    --------
    >>> import numpy as np
    >>> _ = compile_kernel()
    >>> R1 = np.asfortranarray(np.eye(2)); u_star = np.array([1.0, 2.0]); B = np.array([[1.0, 1.0]])
    >>> U, z, rows, sides, mult, its, status = CompiledQP().solve(
    ...     R1, u_star, B, np.array([1.0]), np.array([-np.inf]), B @ u_star, np.zeros(0, np.int64),
    ...     1e-12, 1e-9, 1e-10, 1e-10, 10)
    >>> U.round(12).tolist(), rows.tolist(), sides.tolist(), mult.round(12).tolist(), status
    ([0.0, 1.0], [0], [1], [2.0], 0)
    """

    def __init__(self) -> None:
        self._M = -1

    def solve(
        self, R1: Array, u_star: Array, B: Array, hi: Array, lo: Array, y0: Array, warm: NDArray[np.int64],
        feas_tol: float, accept_tol: float, dep_tol: float, stat_tol: float, max_iter: int,
    ) -> tuple[Array, Array, IntArray, IntArray, Array, int, int]:
        """Run :func:`~gpcbench.control.qp_kernel.solve` (the kernel must be loaded).

        Returns
        -------
        (U, z, rows, sides, multipliers, iterations, status)
            The active rows of B with their sides (+1 upper, −1 lower) and the multipliers of
            the criterion; `status` 0 is a KKT-checked optimum, else an index into
            :data:`REASONS`. U and z are fresh arrays.
        """
        solve = kernel()
        if solve is None:
            raise RuntimeError("qp_kernel is not compiled (compile_kernel)")
        M = u_star.shape[0]
        if M != self._M:
            self._rows, self._sides, self._mult = np.zeros(M, np.int64), np.zeros(M, np.int64), np.zeros(M)
            self._M = M
        U, z = np.empty(M), np.empty(M)
        rows, sides, mult = self._rows, self._sides, self._mult
        status, q, its = solve(R1 if R1.flags.f_contiguous else np.asfortranarray(R1), u_star,
                               B if B.flags.c_contiguous else np.ascontiguousarray(B), hi, lo, y0, warm,
                               feas_tol, accept_tol, dep_tol, stat_tol, max_iter, U, z, rows, sides, mult)
        return U, z, rows[:q].astype(np.intp), sides[:q].copy(), mult[:q].copy(), its, status

    def solve_rows(
        self, R1: Array, u_star: Array, B: Array, hi: Array, lo: Array, y0: Array, warm: IntArray,
        pairs: tuple[IntArray, IntArray] | None, pair_index: tuple[IntArray, NDArray[np.intc], IntArray] | None,
        tols: tuple[float, float, float, float], max_iter: int,
    ) -> tuple[Array, Array, IntArray, Array, int, int]:
        """:meth:`solve` with `warm` and the active rows as indices of the one-sided rows ``C U ≤ d``.

        Without `pairs` the rows of C are those of B (upper sides); with them, pair p is
        ``C[plus[p]] = B[p] = −C[minus[p]]`` and `pair_index` is (pair of each row of C, its
        side: 1 plus, 3 minus, ...) as :class:`~gpcbench.control.ldp.DAQPLeastDistance` caches it.
        `tols` = (feas_tol, accept_tol, dep_tol, stat_tol).

        Returns
        -------
        (U, z, rows, multipliers, iterations, status)
        """
        if pair_index is None:
            codes = warm.astype(np.int64) + 1
        else:
            pair_of, side, _ = pair_index
            codes = (pair_of[warm] + 1) * np.where(side[warm] == 1, 1, -1)
        U, z, rows, sides, mult, its, status = self.solve(
            R1, np.ascontiguousarray(u_star), B, np.ascontiguousarray(hi), np.ascontiguousarray(lo),
            np.ascontiguousarray(y0), codes, *tols, max_iter)
        if pairs is not None:
            rows = np.where(sides > 0, pairs[0][rows], pairs[1][rows])
        return U, z, rows, mult, its, status
