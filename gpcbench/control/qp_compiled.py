"""The compiled dual active-set solve (:mod:`~gpcbench.control.qp_kernel`): loading and calling it.

Like the Riccati kernel (:mod:`~gpcbench.control.riccati`) it is compiled once into numba's
on-disk cache (``make install`` and ``make bench`` call :func:`compile_kernel`, 3-6 s) and
only loaded in a run: :func:`kernel` gives it when it is compiled or cached, else None, and
:class:`~gpcbench.control.qp.ActiveSetQP` then goes on with DAQP and its own numpy method.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from gpcbench.control.kernel_cache import KernelCache

__all__ = ["KERNELS", "REASONS", "CompiledQP", "compile_kernel", "kernel"]

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
I64 = NDArray[np.int64]

#: Why a kernel answer was not taken, by its status (0 is an accepted answer).
REASONS = ("optimal", "infeasible", "iteration limit", "kkt: primal feasibility", "kkt: dual feasibility",
           "kkt: complementarity", "kkt: stationarity")
#: Status codes of :func:`~gpcbench.control.qp_kernel.solve` (OK, INFEASIBLE, ...).
OK = 0


def _sample_args() -> tuple[Any, ...]:
    """Arguments of the layouts :meth:`CompiledQP.solve` passes (for the compile signature)."""
    M, h = 2, 1
    f, i, k = np.zeros(M), np.zeros(h), np.zeros(h, np.int64)
    return (np.asfortranarray(np.eye(M)), f, np.ones((h, M)), i, i, i, k, k, np.zeros((2, h), np.int64), 1.0, 1.0,
            1.0, 1.0, 1, f, f, np.zeros(M, np.int64), f)


def _signature() -> tuple[Any, ...]:
    import numba

    typeof: Any = numba.typeof
    return tuple(typeof(a) for a in _sample_args())


#: The solve's kernel module and its cache (:class:`~gpcbench.control.kernel_cache.KernelCache`).
KERNELS = KernelCache("gpcbench.control.qp_kernel", lambda mod: {"solve": _signature()}, "qp_kernel.solve-*.nbi")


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
    mod = KERNELS.load()
    return None if mod is None else mod.solve


#: Compile the kernels into numba's on-disk cache (or load them); the seconds (``make install``).
compile_kernel = KERNELS.compile


class CompiledQP:
    """The call of the compiled solve, with the row tables of the last row layout.

    Examples
    --------
    >>> import numpy as np
    >>> _ = compile_kernel()
    >>> R1 = np.asfortranarray(np.eye(2)); u_star = np.array([1.0, 2.0]); B = np.array([[1.0, 1.0]])
    >>> U, z, rows, mult, its, status = CompiledQP().solve(
    ...     R1, u_star, B, np.array([1.0]), np.array([-np.inf]), B @ u_star, np.zeros(0, np.intp), None,
    ...     (1e-12, 1e-11, 1e-10, 1e-10), 10)
    >>> U.round(12).tolist(), rows.tolist(), mult.round(12).tolist(), status
    ([0.0, 1.0], [0], [2.0], 0)
    """

    def __init__(self) -> None:
        self._layout: tuple[Any, int] = (None, -1)
        self._tables: tuple[I64, I64] = (np.zeros(0, np.int64), np.zeros((2, 0), np.int64))

    def _tables_for(self, pairs: tuple[IntArray, IntArray] | None, h: int) -> tuple[I64, I64]:
        """(code_of, row_of) of :func:`~gpcbench.control.qp_kernel.solve` for this layout (cached)."""
        if self._layout[0] is not pairs or self._layout[1] != h:
            idx = np.arange(h, dtype=np.int64)
            if pairs is None:
                code_of, row_of = idx + 1, np.stack([idx, idx])
            else:
                plus, minus = pairs
                code_of = np.zeros(plus.size + minus.size, np.int64)
                code_of[plus], code_of[minus] = idx + 1, -(idx + 1)
                row_of = np.stack([plus, minus]).astype(np.int64)
            self._layout, self._tables = (pairs, h), (code_of, row_of)
        return self._tables

    def solve(
        self, R1: Array, u_star: Array, B: Array, hi: Array, lo: Array, y0: Array, warm: IntArray,
        pairs: tuple[IntArray, IntArray] | None, tols: tuple[float, float, float, float], max_iter: int,
    ) -> tuple[Array, Array, IntArray, Array, int, int]:
        """Run :func:`~gpcbench.control.qp_kernel.solve` (the kernel must be loaded) on ``lo ≤ B U ≤ hi``.

        `warm` and the returned active rows index the one-sided rows ``C U ≤ d``: without
        `pairs` those of B (upper sides; lo = −inf), with pairs = (plus, minus) row p of B is
        ``C[plus[p]] = −C[minus[p]]``. `tols` = (feas_tol, accept_tol, dep_tol, stat_tol).

        Returns
        -------
        (U, z, rows, multipliers, iterations, status)
            The multipliers are those of the criterion; `status` 0 is a KKT-checked optimum,
            else an index into :data:`REASONS`.
        """
        solve = kernel()
        if solve is None:
            raise RuntimeError("qp_kernel is not compiled (compile_kernel)")
        M = u_star.shape[0]
        code_of, row_of = self._tables_for(pairs, B.shape[0])
        U, z, rows, mult = np.empty(M), np.empty(M), np.empty(M, np.int64), np.empty(M)
        c = np.ascontiguousarray
        status, q, its = solve(R1 if R1.flags.f_contiguous else np.asfortranarray(R1), c(u_star), c(B), c(hi), c(lo),
                               c(y0), c(warm, dtype=np.int64), code_of, row_of, *tols, max_iter, U, z, rows, mult)
        return U, z, rows[:q], mult[:q], its, status
