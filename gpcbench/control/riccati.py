"""Square-root Riccati recursion: the GPC criterion solved in time linear in the horizon.

The dense square-root solve (:mod:`~gpcbench.control.solve`) condenses the prediction into
F, G and factors a ((N-No)·ny + Nu·nu) × Nu·nu matrix: O(N²) memory, O(N³) flops. The same
least-squares problem kept in its stage-wise form ``x(j+1) = A x(j) + B u(j)`` is solved
here by a backward recursion of small Householder QRs, one per sample of the horizon, and
a forward pass (the square-root, QR-based Riccati recursion): O(N) in all, and F, G are
never formed. It never squares the problem (no normal equations), so it keeps the dense
QR's accuracy at λu = 1e-8, and gives the same moves, cost and predicted outputs to
rounding (``tests/test_riccati.py`` compares them on 600 seeded problems).

The recursion runs as a numba kernel (:mod:`~gpcbench.control.riccati_kernel`) with an
on-disk cache. Compiling it takes 8-11 s and loading the cache about 0.7 s, so a
solve never compiles: :func:`compile_kernel` does (``make install`` and ``make bench``
call it), and :func:`kernel` gives the kernel only when it is compiled or cached, else
None — then :class:`~gpcbench.control.gpc.GPCController` keeps the dense solve.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from gpcbench.control.kernel_cache import KernelCache
from gpcbench.control.predict import Predictor
from gpcbench.control.solve import SquareRootSolver

__all__ = ["KERNELS", "RiccatiSolver", "WindowSolver", "compile_kernel", "kernel"]

Array = NDArray[np.float64]

#: The recursion's kernel module and its cache (:class:`~gpcbench.control.kernel_cache.KernelCache`).
KERNELS = KernelCache("gpcbench.control.riccati_kernel", lambda mod: {"recursion": _signature(mod)},
                      "riccati_kernel.recursion-*.nbi")


def _signature(mod: Any) -> tuple[Any, ...]:
    """Numba argument types of :func:`riccati_kernel.recursion` for the sizes used here."""
    solver = RiccatiSolver(3, 0, 2, 3, False, 2, 1, 1, np.ones(1), np.eye(1))
    import numba

    typeof: Any = numba.typeof
    return tuple(typeof(a) for a in solver._args())


def kernel() -> Any:
    """Return the compiled recursion, or None when it is neither compiled nor in numba's cache.

    Loads the cache on the first call of a process (about 0.7 s with the numba import);
    never compiles (:func:`compile_kernel` does).

    Returns
    -------
    callable or None
        ``riccati_kernel.recursion``, ready to run without compiling.

    Examples
    --------
    >>> _ = compile_kernel()   # seconds once per installation, then numba's cache
    >>> kernel() is not None
    True
    """
    mod = KERNELS.load()
    return None if mod is None else mod.recursion


#: Compile the kernels into numba's on-disk cache (or load them); the seconds (``make install``).
compile_kernel = KERNELS.compile


class RiccatiSolver:
    """Buffers of the square-root Riccati solve for one window, sizes and weights.

    Solves the same problem as :class:`~gpcbench.control.solve.SquareRootSolver` on the
    F, G of :class:`~gpcbench.control.predict.Predictor` for (N, No, Nu, incremental):
    ``min Σ_{j=No+1..last} ‖Qy (C x(j) − w(j))‖² + Σ_{i<Nu} ‖W u(i)‖²`` with
    ``x(j+1) = A x(j) + B u(j)``; absolute with Nu < N holds the last move to the end,
    incremental has no move after Nu.

    Parameters
    ----------
    N, No, Nu : int
        Prediction, insensitivity and control horizons (checked by the caller).
    last : int in No+1..N
        Last criterion row.
    incremental : bool
        Moves after Nu are zero (else the last is held).
    nx, ny, nu : int
        Numbers of states, outputs and inputs.
    qy : (ny,) ndarray
        Diagonal of the square-root output weight of one sample.
    W : (nu, nu) ndarray
        Square-root input weight of one move (``np.diag(qu)`` for a diagonal one).

    Attributes
    ----------
    U : (Nu·nu,) ndarray
        The moves of the last :meth:`solve`.
    predicted : ((last-No)·ny,) ndarray
        ŷ(k+No+1), ..., ŷ(k+last) under U.
    cost : float
        The criterion at U.

    Notes
    -----
    Stage j holds ``V_j(x) = ‖P_j x − p_j‖² + c_j``, the optimal cost from x(j) = x on.
    ``V_j`` follows from ``V_{j+1}`` by one Householder QR of
    ``[[W, 0, 0], [P B, P A, p], [0, Qy C, Qy w(j)]]`` (columns u, x, right-hand side):
    its triangular factor ``[[R_uu, R_ux, r_u], [0, P_j, p_j], [0, 0, ρ]]`` gives the
    optimal move ``u(j) = R_uu⁻¹ (r_u − R_ux x(j))`` and ``c_j = c_{j+1} + ρ²``
    (an orthogonal reduction of the same stacked system as eqs. 26-29, stage by stage).
    The moves follow in a forward pass from x(0). A held move is carried as a state
    ([x; u] with ``[[A, B], [0, I]]``). As in the dense solve, a criterion whose bound
    on cond(R1) (qu_min against ‖Qy G‖_F, computed from the Markov parameters without
    forming G) exceeds 1/RCOND_TOL is left to the dense solve with its rank test.

    Examples
    --------
    A double integrator, 10 steps, against the dense square-root solve:

    >>> from gpcbench.control import prediction_matrices, solve_square_root
    >>> A = np.array([[1.0, 0.1], [0.0, 1.0]]); B = np.array([[0.005], [0.1]]); C = np.array([[1.0, 0.0]])
    >>> x, w = np.array([0.0, 0.0]), np.full(10, 1.0)
    >>> ric = RiccatiSolver(10, 0, 10, 10, False, 2, 1, 1, np.ones(1), np.full((1, 1), 1e-3))
    >>> _ = compile_kernel()
    >>> ric.solve(kernel(), A, B, C, x, w)
    True
    >>> U, cost = solve_square_root(*prediction_matrices(A, B, C, 10), x, w, 1.0, 1e-3)
    >>> bool(np.allclose(ric.U, U, rtol=1e-10, atol=0)), bool(abs(ric.cost - cost) < 1e-12 * cost)
    (True, True)
    """

    def __init__(self, N: int, No: int, Nu: int, last: int, incremental: bool, nx: int, ny: int, nu: int,
                 qy: Array, W: Array) -> None:
        self.N, self.No, self.Nu, self.last = N, No, Nu, last
        self.blocking = not incremental and Nu < N
        n = nx + nu if self.blocking else nx
        self.qy = np.ascontiguousarray(qy, dtype=float)
        self.W = np.ascontiguousarray(W, dtype=float)
        self.bound = np.array([Nu * float(np.sum(self.W * self.W)),
                               float(np.linalg.svd(self.W, compute_uv=False).min()),
                               float(self.qy.max()) ** 2])
        self.U = np.zeros(Nu * nu)
        self.predicted = np.zeros((last - No) * ny)
        self.cost = 0.0
        # Own C-contiguous copies of the inputs: one argument layout, the one compiled.
        self._in = (np.zeros((nx, nx)), np.zeros((nx, nu)), np.zeros((ny, nx)), np.zeros(nx),
                    np.zeros((last - No) * ny))
        self._work = (
            np.zeros((nu + n + ny, nu + n + 1)), np.zeros((n, n)), np.zeros(n),
            np.zeros((Nu, nu, nu)), np.zeros((Nu, nu, nx)), np.zeros((Nu, nu)),
            np.zeros(n), np.zeros(nx), np.zeros((nx, nu)), np.zeros(last), np.zeros(last),
            np.zeros((ny, nu)),
        )

    def _args(self) -> tuple[Any, ...]:
        return (*self._in, self.qy, self.W, self.No, self.Nu, self.last, self.blocking, self.bound,
                self.U, self.predicted, *self._work)

    def solve(self, run: Any, A: Array, B: Array, C: Array, x: Array, w: Array) -> bool:
        """Solve for the model (A, B, C), state x and stacked references w (no checks).

        Parameters
        ----------
        run : callable
            The kernel (:func:`kernel`).
        A : (nx, nx) ndarray
            Discrete state matrix.
        B : (nx, nu) ndarray
            Discrete input matrix.
        C : (ny, nx) ndarray
            Output matrix.
        x : (nx,) ndarray
            State x(0).
        w : ((last-No)·ny,) ndarray
            References of the criterion rows.

        Returns
        -------
        bool
            False when the criterion is too ill-conditioned for the regular solve (the
            caller then solves densely); else :attr:`U`, :attr:`cost` and
            :attr:`predicted` hold the result.
        """
        for buf, arr in zip(self._in, (A, B, C, x, w), strict=True):
            np.copyto(buf, arr)
        status, cost = run(*self._args())
        self.cost = cost
        return bool(status == 0)


class WindowSolver:
    """Solver buffers of one solve window: criterion rows No+1..last of an N-step prediction.

    Either the Riccati recursion (:attr:`riccati`) or the dense F, G and QR
    (:attr:`predictor`, :attr:`solver`); with the recursion, the dense buffers are allocated
    on first use (a criterion too ill-conditioned for the recursion's regular solve, or a
    constrained step), so a long horizon never allocates its O(N²) F and G otherwise.

    Parameters
    ----------
    N, No, Nu, last : int
        Horizons and last criterion row (checked by the caller).
    incremental : bool
        Moves after Nu are zero (else the last is held).
    nx, ny, nu : int
        Numbers of states, outputs and inputs.
    qy : (ny,) ndarray
        Square-root output weight of one sample (diagonal).
    qu : (nu,) or (nu, nu) ndarray
        Square-root input weight of one move (diagonal or matrix).
    riccati : bool
        Solve by the recursion.
    """

    def __init__(self, N: int, No: int, Nu: int, last: int, incremental: bool, nx: int, ny: int, nu: int,
                 qy: Array, qu: Array, riccati: bool) -> None:
        self.rows = (last - No) * ny
        self._sizes = (N, No, Nu, last, incremental, nx, ny, nu)
        self._qy, self._qu = qy, qu
        self._dense: tuple[Predictor, SquareRootSolver] | None = None
        self.riccati = None
        if riccati:
            W = qu if qu.ndim == 2 else np.diag(qu)
            self.riccati = RiccatiSolver(N, No, Nu, last, incremental, nx, ny, nu, qy, W)
        else:
            self._buffers()  # allocated once, here

    def _buffers(self) -> tuple[Predictor, SquareRootSolver]:
        if self._dense is None:
            N, No, Nu, last, incremental, nx, ny, nu = self._sizes
            W = self._qu
            qu = np.asarray(np.kron(np.eye(Nu), W) if W.ndim == 2 else np.tile(W, Nu), dtype=np.float64)
            self._dense = (Predictor(N, No, Nu, incremental, nx, ny, nu),
                           SquareRootSolver(self.rows, Nu * nu, np.tile(self._qy, last - No), qu))
        return self._dense

    @property
    def predictor(self) -> Predictor:
        """F, G of the window (:class:`~gpcbench.control.predict.Predictor`)."""
        return self._buffers()[0]

    @property
    def solver(self) -> SquareRootSolver:
        """The dense square-root solve of the window."""
        return self._buffers()[1]
