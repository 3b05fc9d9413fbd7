"""State-space GPC: the controller that re-linearizes the model and solves every sample.

Paper sections 2.3-3.2, one pipeline: linearize (:mod:`~gpcbench.control.linearize`, eqs. 4-12)
→ compose the state-space model (:mod:`~gpcbench.control.compose`, eq. 14 or 18-22) →
discretize (:mod:`~gpcbench.control.discretize`, eq. 15) → predict ŷ = F X(k) + G U
(:mod:`~gpcbench.control.predict`, eqs. 23-24) → square-root solve of criterion (17)
(:mod:`~gpcbench.control.solve`, eqs. 25-30). :meth:`GPCController.step` runs it every sample
of the closed loop, :meth:`GPCController.solve` on the shrinking windows of the planner.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_choice, check_int, check_real, format_shape
from gpcbench.control.constrained import DriveConstraints
from gpcbench.control.discretize import (
    DEFAULT_SERIES_ORDER,
    INCREMENTS,
    METHODS,
)
from gpcbench.control.model import ControllerModel
from gpcbench.control.predict import check_horizons
from gpcbench.control.riccati import WindowSolver, compile_kernel, kernel
from gpcbench.control.sample_model import SampleModel
from gpcbench.control.sample_model import compile_kernel as compile_sample_kernel
from gpcbench.control.solve import expand_weight
from gpcbench.control.steps import GPCSolution, GPCStep, _stage_times
from gpcbench.errors import DimensionError, SimulationError

__all__ = [
    "LINEARIZATIONS",
    "RICCATI_FROM_ROWS",
    "SOLVERS",
    "SOLVE_STAGES",
    "STAGES",
    "VARIANTS",
    "ControllerModel",
    "GPCController",
    "GPCSolution",
    "GPCStep",
]

#: Accepted values of ``variant``.
VARIANTS = ("absolute", "incremental")
#: Stages of one GPC solve, in execution order: the keys of :attr:`GPCStep.stage_times`. With the
#: compiled kernels (:mod:`~gpcbench.control.sample_kernel`) the linearization stage also evaluates
#: g(y) (one pose factor for both), which the numpy path does in the composition.
SOLVE_STAGES = ("composition", "linearization", "discretization", "prediction", "solve")
#: Stages of the controller's whole step each sample: encoders → forward kinematics → observer →
#: GPC. The one definition; ``/controller/stats``, the planner and the stage bars take it from here.
STAGES = ("kinematics", "observer", *SOLVE_STAGES)
#: Accepted values of ``linearization``.
LINEARIZATIONS = ("difference", "tangent")
#: Accepted values of ``solver``.
SOLVERS = ("auto", "dense", "riccati")
#: ``compiled`` of :class:`GPCController`: when the model stages run as numba kernels.
COMPILED = ("auto", "always", "never")
#: ``solver="auto"`` takes the Riccati recursion from this many criterion rows (samples
#: No+1..last) on, when its compiled kernel is cached; below, the dense QR is as fast
#: (benchmarks/README.md, "Long horizons").
RICCATI_FROM_ROWS = 16
#: Solve windows (N, No, last) other than the controller's own whose buffers are kept.
_WINDOW_CACHE = 4

Array = NDArray[np.float64]


# --------------------------------------------------------------------------- controller


class GPCController:
    """Absolute or incremental state-space GPC with the model re-linearized every sample.

    Parameters
    ----------
    model : ControllerModel
        Controller's view of the robot (``ny``, ``nu``, ``drift``, ``input_matrix``,
        ``to_actuator``; optionally ``drift_batch(y, V) -> (k, ny)``, the drift at every
        row of V, which the linearization then calls once per sample).
    dt : float > 0
        Sample time δ [s].
    prediction_horizon : int >= 1, optional
        N (default 10).
    control_horizon : int in 1..N, optional
        Nu (default None = N). Absolute: the last move is held (blocking);
        incremental: later increments are zero.
    insensitivity_horizon : int in 0..N-1, optional
        No (default 0): the first No predicted outputs are not penalized.
    output_weight : float or (ny,) array_like, >= 0, optional
        Square-root output weight λy, diagonal of Qy (default 1.0) [1/m].
    input_weight : float or (nu,) or (nu, nu) array_like, >= 0, optional
        Square-root input weight λu, diagonal of Qu (default 3e-5) [1/N]; for
        the incremental variant it weights ũ = u̇ [s/N] (the paper's Δλu). A (nu, nu)
        matrix W is the square-root weight ‖W u‖² of one move (e.g. the internal force
        weighted less, for a preload).
    variant : {"absolute", "incremental"}, optional
        Absolute (eq. 14, state [y, ẏ]) or incremental (eqs. 18-22, state
        [y, ẏ, ÿ], input ũ, offset-free with an observer-estimated ÿ).
    linearization : {"difference", "tangent"}, optional
        Exact linearization by differences (eqs. 4-12, default) or tangent
        linearization with affine remainder (for comparison).
    discretization : {"series", "zoh"}, optional
        Truncated series (eq. 15, default) or exact ZOH.
    series_order : int >= 1, optional
        Series order K (default :data:`~gpcbench.control.discretize.DEFAULT_SERIES_ORDER`).
    kappa : float > 0, optional
        κ of the difference linearization (default 1e-8).
    constraints : DriveConstraints, optional
        Drive-force limits imposed by :meth:`step` (:mod:`~gpcbench.control.constrained`);
        default None: unconstrained. :meth:`solve` (the planner's windows) ignores them.
    solver : {"auto", "dense", "riccati"}, optional
        How the criterion is solved: the dense square-root QR of F, G (eqs. 23-30) or the
        square-root Riccati recursion (:mod:`~gpcbench.control.riccati`, linear in N, the
        same result to rounding). "auto" (default) takes the recursion for windows of at
        least :data:`RICCATI_FROM_ROWS` criterion rows when its compiled kernel is in
        numba's cache (``make install`` compiles it), else the dense QR; "riccati" compiles
        the kernel if needed (seconds, once per installation). The constrained step always
        solves densely (its QP works on the dense factor).
    compiled : {"auto", "always", "never"}, optional
        Model stages as the numba kernels of :mod:`~gpcbench.control.sample_kernel` (~30 µs
        less per N = 10 step; numba costs a process 0.5-1 s and ~110 MB once). "auto": only
        where numba is loaded anyway (constraints, a Riccati window) and cached; "always" compiles.
    increment : {"continuous", "discrete"}, optional
        Incremental variant only: the paper's model of ũ = u̇ held over the sample (default;
        u ramps inside it) or the step u(k) = u(k-1) + δ ũ held over the sample, the one the
        drives get (:func:`~gpcbench.control.discretize.discrete_increment`; state [y, ẏ, ÿ⁻]).

    Raises
    ------
    DimensionError
        (a ``ValueError``) for a weight of the wrong shape.
    ValueError
        Naming the invalid argument and its allowed range.

    Notes
    -----
    Per sample (:meth:`step`): linearize f with the difference decomposition (eqs. 4-12)
    → compose g(y) and the continuous model (eq. 14 or 21-22) → discretize (eq. 15) →
    F, G for rows No+1..N (eqs. 23-24) → square-root solve (eqs. 26-30) → apply the
    first move (receding horizon). :meth:`solve` runs the same pipeline on another
    window (N, No, last) and returns the whole sequence (the shrinking-horizon planner of
    :mod:`gpcbench.planning`). Buffers, the G index table and the Qu block are allocated
    once here (and once per other window).

    Examples
    --------
    >>> import numpy as np
    >>> class DoubleIntegrator:
    ...     ny = nu = 1
    ...     def drift(self, y, v): return np.zeros(1)
    ...     def input_matrix(self, y): return np.eye(1)
    ...     def to_actuator(self, u, y): return u
    >>> ctrl = GPCController(DoubleIntegrator(), 0.02, prediction_horizon=10, input_weight=1e-3)
    >>> out = ctrl.step(np.zeros(2), np.full((10, 1), 0.01))   # x_hat = [y, ẏ]
    >>> bool(out.u[0] > 0), out.predicted.shape
    (True, (10, 1))

    The whole sequence of another window: rows 9..10 of a 10-step horizon, 10 moves.

    >>> sol = ctrl.solve([0.0, 0.0], [0.01, 0.01], window=(10, 8, 10))
    >>> sol.sequence.shape, bool(abs(sol.predicted[-1, 0] - 0.01) < 1e-3)
    ((10, 1), True)
    """

    def __init__(
        self,
        model: ControllerModel,
        dt: float,
        *,
        prediction_horizon: int = 10,
        control_horizon: int | None = None,
        insensitivity_horizon: int = 0,
        output_weight: ArrayLike = 1.0,
        input_weight: ArrayLike = 3e-5,
        variant: str = "absolute",
        linearization: str = "difference",
        discretization: str = "series",
        series_order: int = DEFAULT_SERIES_ORDER,
        kappa: float = 1e-8,
        constraints: DriveConstraints | None = None,
        solver: str = "auto",
        increment: str = "continuous",
        compiled: str = "auto",
    ) -> None:
        for attr in ("drift", "input_matrix", "to_actuator"):
            if not callable(getattr(model, attr, None)):
                raise ValueError(f"model: expected a ControllerModel with a method {attr}()")
        ny = check_int("model.ny", getattr(model, "ny", None), 1)
        nu = check_int("model.nu", getattr(model, "nu", None), 1)
        self.dt = check_real("dt", dt, lo=0.0, lo_open=True, unit="s")
        N, No, Nu = check_horizons(prediction_horizon, insensitivity_horizon, control_horizon)
        self.variant = check_choice("variant", variant, VARIANTS)
        self.linearization = check_choice("linearization", linearization, LINEARIZATIONS)
        self.discretization = check_choice("discretization", discretization, METHODS)
        self.series_order = check_int("series_order", series_order, 1)
        self.kappa = check_real("kappa", kappa, lo=0.0, lo_open=True)
        self.solver = check_choice("solver", solver, SOLVERS)
        if self.solver == "riccati":
            compile_kernel()
        self.increment = check_choice("increment", increment, INCREMENTS)
        self.compiled = check_choice("compiled", compiled, COMPILED)
        if self.compiled == "always":
            compile_sample_kernel()

        self.model = model
        self.ny, self.nu = ny, nu
        self.N, self.No, self.Nu = N, No, Nu
        self.incremental = variant == "incremental"
        # One weight per output / input, tiled over the blocks of each window.
        self._qy_unit = expand_weight("output_weight", output_weight, ny, "ny", ny)
        if np.ndim(input_weight) == 2:  # a full square-root weight matrix of one move
            self._qu_unit = check_array("input_weight", input_weight, (nu, nu)).copy()
        else:
            self._qu_unit = expand_weight("input_weight", input_weight, nu, "nu", nu)

        if constraints is not None and (constraints.nu, constraints.control_horizon) != (nu, Nu):
            raise ValueError(f"constraints: expected nu = {nu}, control_horizon = {Nu}")
        self.constraints = constraints
        needs_numba = constraints is not None or self._takes_riccati(No, N)
        use_kernels = self.compiled == "always" or (self.compiled == "auto" and needs_numba)
        self._sample = SampleModel(model, self.dt, self.incremental, linearization, self.discretization,
                                   self.series_order, self.kappa, self.increment == "discrete", use_kernels)
        self.nx = self._sample.nx
        self._C = self._sample.C
        self._default = self._make_window(N, No, Nu, N)
        self._windows: dict[tuple[int, int, int], WindowSolver] = {}
        self._u_prev = np.zeros(nu)
        self._f_prev: Array | None = None
        #: Number of samples solved with the minimum-norm fallback (singular R1).
        self.fallback_count = 0

    def _takes_riccati(self, No: int, last: int) -> bool:
        """Whether a window of rows No+1..last is solved by the Riccati recursion (``solver``)."""
        return self.solver == "riccati" or (
            self.solver == "auto" and self.constraints is None and last - No >= RICCATI_FROM_ROWS
            and kernel() is not None)

    def _make_window(self, N: int, No: int, Nu: int, last: int) -> WindowSolver:
        """Allocate the buffers for rows No+1..last of an N-step prediction with Nu moves."""
        win = WindowSolver(N, No, Nu, last, self.incremental, self.nx, self.ny, self.nu, self._qy_unit,
                           self._qu_unit, self._takes_riccati(No, last))
        if self._sample.kernels is not None:  # the compiled Markov table (sample_kernel)
            win.predictor.kernel = self._sample.kernels.markov_table
        return win

    def _window(self, window: tuple[int, int, int]) -> tuple[WindowSolver, tuple[int, int, int]]:
        """Check a window (N, No, last) and return its (cached) buffers, input horizon N."""
        N_w, No_w, last_w = window
        N, No, _ = check_horizons(N_w, No_w, None)
        last = check_int("window last", last_w, No + 1, N, f"in No+1..N (No = {No}, N = {N})")
        key = (N, No, last)
        if key == (self.N, self.No, self.N) and self.Nu == self.N:
            return self._default, key
        win = self._windows.get(key)
        if win is None:
            if len(self._windows) >= _WINDOW_CACHE:
                del self._windows[next(iter(self._windows))]  # the oldest
            win = self._windows[key] = self._make_window(N, No, N, last)
        return win, key

    def reset(self, u0: ArrayLike | None = None) -> None:
        """Reset the input integrator of the incremental variant.

        Parameters
        ----------
        u0 : (nu,) array_like, optional
            GPC input u(k-1) before the first step [N] (default zeros). Ignored
            by the absolute variant except as the value of :attr:`u_prev`.
        """
        self._u_prev = np.zeros(self.nu) if u0 is None else check_array("u0", u0, (self.nu,)).copy()
        self.fallback_count = 0
        self._f_prev = None
        if self.constraints is not None:
            self.constraints.reset()

    def linearize(self, y: Array, ydot: Array) -> tuple[Array, Array, Array, Array | None]:
        """Linearize at (y, ẏ) (ny,) as :meth:`step` does: fresh (a1, a2, g, d), as :meth:`linearized`."""
        y, ydot = (check_array(name, a, (self.ny,)).copy() for name, a in (("y", y), ("ydot", ydot)))
        a1, a2, d = self._sample.coefficients(y, ydot)
        return a1, a2, check_array("model.input_matrix(y)", self.model.input_matrix(y), (self.ny, self.nu)), d

    def linearized(self, y: Array | None = None, ydot: Array | None = None) -> tuple[Array, Array, Array, Array | None]:
        """Return the continuous model of the last solve: (a1, a2, g, d) of ÿ = a1 y + a2 ẏ (+ d) + g u.

        a1, a2 (ny, ny) [1/s², 1/s], g (ny, nu), d (ny,) the tangent remainder or None; `y`, `ydot`
        are ignored (:data:`gpcbench.control.estimator.LinearizedModel`). RuntimeError before a solve.
        """
        last = self._sample.last
        if last is None:
            raise RuntimeError("linearized(): the controller has not solved yet")
        a1, a2, g, d = last  # buffers of the sample model: copies
        return a1.copy(), a2.copy(), g.copy(), None if d is None else d.copy()

    @property
    def u_prev(self) -> Array:
        """(nu,) ndarray: the GPC input applied at the previous sample (copy)."""
        return self._u_prev.copy()

    def _state(self, x_hat: ArrayLike) -> Array:
        """Check the state vector [y, ẏ, ÿ] (or [y, ẏ] for the absolute variant)."""
        ny = self.ny
        xa = np.asarray(x_hat, dtype=float)
        if xa.shape != (3 * ny,) and (self.incremental or xa.shape != (2 * ny,)):
            alt = "" if self.incremental else f" or ({2 * ny},)"
            raise DimensionError(f"x_hat: expected ({3 * ny},){alt}, got {format_shape(xa.shape)}")
        if not all(map(math.isfinite, xa.tolist())):
            raise ValueError("x_hat must be finite (no NaN or inf)")
        return xa

    def _run(
        self, win: WindowSolver, xa: Array, w: Array, dense: bool = False
    ) -> tuple[Array, float, Array, tuple[float, float, float, float, float, float]]:
        """Run the GPC pipeline on one window: (U, cost, ŷ, clock readings of the stages).

        U and ŷ may be buffers of the window, overwritten by its next solve.
        """
        x, A, B, (t0, t1, t2, t3) = self._sample.run(xa)
        clock = time.perf_counter

        # The square-root Riccati recursion predicts stage by stage inside the solve (its
        # prediction stage takes no time); it leaves an ill-conditioned criterion to the QR.
        ric = win.riccati
        if ric is not None and not dense and ric.solve(kernel(), A, B, self._C, x, w):
            return ric.U, ric.cost, ric.predicted, (t0, t1, t2, t3, t3, clock())

        # Prediction matrices, rows No+1..N (eqs. 23-24), cut at the window's last row.
        F, G = win.predictor.build(A, B, self._C)
        if win.rows != F.shape[0]:
            F, G = F[: win.rows], G[: win.rows]
        t4 = clock()

        # Square-root solve (eqs. 26-30).
        U, cost, fallback = win.solver.solve(F, G, x, w)
        predicted = G.dot(U)
        predicted += win.solver.free
        t5 = clock()
        if fallback:
            self.fallback_count += 1
        return U, cost, predicted, (t0, t1, t2, t3, t4, t5)

    def discrete_model(self, x_hat: ArrayLike) -> tuple[Array, Array, Array, dict[str, float]]:
        """Return the discrete model of this sample: the pipeline of :meth:`step` up to eq. (15).

        Parameters
        ----------
        x_hat : (3·ny,) array_like
            State [y, ẏ, ÿ] as in :meth:`step` (absolute variant: also (2·ny,)).

        Returns
        -------
        x : (nx,) ndarray
            The model state at `x_hat` (absolute [y, ẏ], incremental [y, ẏ, ÿ]).
        A : (nx, nx) ndarray
            State matrix of x(k+1) = A x(k) + B u(k) over one sample δ.
        B : (nx, nu) ndarray
            Input matrix (absolute: u [N]; incremental: ũ = u̇ [N/s]).
        stage_times : dict of str to float
            Seconds spent in ``linearization``, ``composition`` and ``discretization``.

        Examples
        --------
        >>> import numpy as np
        >>> class DoubleIntegrator:
        ...     ny = nu = 1
        ...     def drift(self, y, v): return np.zeros(1)
        ...     def input_matrix(self, y): return np.eye(1)
        ...     def to_actuator(self, u, y): return u
        >>> x, A, B, _ = GPCController(DoubleIntegrator(), 0.1).discrete_model([0.0, 1.0])
        >>> A.round(12).tolist(), B.round(12).tolist()
        ([[1.0, 0.1], [0.0, 1.0]], [[0.005], [0.1]])
        """
        x, A, B, t = self._sample.run(self._state(x_hat))
        times = {"linearization": t[1] - t[0], "composition": t[2] - t[1], "discretization": t[3] - t[2]}
        return x.copy(), np.array(A, dtype=float), np.array(B, dtype=float), times

    def step(self, x_hat: ArrayLike, w_preview: ArrayLike) -> GPCStep:
        """Compute the control action for one sample.

        Parameters
        ----------
        x_hat : (3·ny,) array_like
            Estimated state [y, ẏ, ÿ] [m, m/s, m/s²] (e.g. from
            :class:`~gpcbench.control.observer.KalmanObserver`). The absolute variant
            uses the first 2·ny entries and also accepts a (2·ny,) vector.
        w_preview : (N, ny) array_like
            References w(k+1), ..., w(k+N) [m, rad]; rows No..N-1 enter the
            criterion.

        Returns
        -------
        GPCStep
            Actuator command, applied input, increment, cost, stage times and
            predicted outputs.

        Raises
        ------
        DimensionError
            (a ``ValueError``) for wrong shapes.
        ValueError
            For non-finite inputs.
        SimulationError
            (a ``RuntimeError``) if the model produced a non-finite solution.
        """
        ny, nu = self.ny, self.nu
        xa = self._state(x_hat)
        w_all = check_array("w_preview", w_preview, (self.N, ny))
        constraints = self.constraints
        U, cost, predicted, t = self._run(self._default, xa, w_all[self.No :].reshape(-1),
                                          dense=constraints is not None)
        if not math.isfinite(cost):
            raise SimulationError("GPC solve produced a non-finite cost; check the model")
        qp, amap, stage_times, unconstrained = None, None, _stage_times(t), U
        if constraints is not None:
            t5 = time.perf_counter()
            U, cost, qp, amap = constraints.solve(self._default.solver, U, cost, self.model, xa[:ny],
                                                  self._u_prev, self._f_prev)
            stage_times["solve"] += time.perf_counter() - t5

        # Fresh arrays only: U and ŷ are buffers of the window, u is kept as u(k-1).
        if self.incremental:
            du = U[:nu].copy()
            u = self.dt * du
            u += self._u_prev
        else:
            du = None
            u = U[:nu].copy()
        self._u_prev = u
        if U is not unconstrained:  # ŷ = F x + G U of the constrained U; F x is the solver's free response
            predicted = self._default.predictor.G.dot(U)
            predicted += self._default.solver.free
        if amap is None:
            actuator = np.asarray(self.model.to_actuator(u.copy(), xa[:ny].copy()), dtype=float)
        else:  # the affine map the constraints were written with: the same forces, computed once
            actuator = amap[1] + (u if amap[0] is None else amap[0].dot(u))
        if constraints is not None:  # the previous forces, for the constraints' rate limits
            self._f_prev = actuator.copy()
        return GPCStep(actuator=actuator, u=u.copy(), du=du, cost=cost, stage_times=stage_times,
                       predicted=predicted.reshape(self.N - self.No, ny).copy(), qp=qp)

    def solve(
        self, x_hat: ArrayLike, w: ArrayLike, window: tuple[int, int, int] | None = None
    ) -> GPCSolution:
        """Solve one window and return the whole optimal sequence; no input is applied.

        Parameters
        ----------
        x_hat : (3·ny,) array_like
            State [y, ẏ, ÿ] as in :meth:`step` (absolute variant: also (2·ny,)).
        w : (last-No, ny) or ((last-No)·ny,) array_like
            References of the criterion rows No+1..last [m, rad] (with ``window=None``:
            No+1..N of the controller).
        window : (N, No, last) tuple of int, optional
            Prediction horizon N >= 1, insensitivity horizon No in 0..N-1 and last
            criterion row `last` in No+1..N; the input horizon is N (the moves after
            `last` only carry their penalty). Default None: the controller's own N, No
            and Nu with rows up to N. The buffers of the last few windows are kept.

        Returns
        -------
        GPCSolution
            The sequence, the cost, the stage times and the predicted outputs.

        Raises
        ------
        ValueError
            For wrong shapes (a ``DimensionError``), non-finite inputs or a window
            outside the ranges above.
        SimulationError
            (a ``RuntimeError``) if the model produced a non-finite solution.

        Notes
        -----
        The shrinking-horizon planner (paper §3.3, eqs. 31-32) calls this every sample
        with the windows of :func:`gpcbench.planning.plan_schedule`. :meth:`step` runs the
        same pipeline on the default window. Example: see :class:`GPCController`.
        """
        ny = self.ny
        if window is None:
            win, (N, No, last) = self._default, (self.N, self.No, self.N)
        else:
            win, (N, No, last) = self._window(window)
        xa = self._state(x_hat)
        n_rows = last - No
        w_arr = check_array("w", w, (n_rows, ny)) if np.ndim(w) == 2 else check_array("w", w, (n_rows * ny,))
        U, cost, predicted, t = self._run(win, xa, w_arr.reshape(-1))
        if not (math.isfinite(cost) and np.isfinite(U).all()):
            raise SimulationError(
                f"GPC solve (N = {N}, No = {No}, last = {last}) produced non-finite values; check the model"
            )
        return GPCSolution(
            sequence=U.reshape(-1, self.nu).copy(),
            cost=cost,
            stage_times=_stage_times(t),
            predicted=predicted.reshape(n_rows, ny).copy(),
        )
