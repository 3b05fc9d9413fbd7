"""The discrete model of one sample: linearize → compose → discretize (paper eqs. 4-15).

The first three stages of every GPC solve (:class:`~gpcbench.control.gpc.GPCController`):
the difference (or tangent) linearization of the drift at the current state
(:mod:`~gpcbench.control.linearize`, eqs. 4-12), the continuous state-space model
(:mod:`~gpcbench.control.compose`, eq. 14 or 18-22) and its discretization over one sample
(:mod:`~gpcbench.control.discretize`, eq. 15; for the discrete increment form
:func:`~gpcbench.control.discretize.discrete_increment`). Buffers are allocated once.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gpcbench._validate import check_array
from gpcbench.control.compose import StateSpace
from gpcbench.control.discretize import SeriesEvaluator, discretize_augmented
from gpcbench.control.discretize import discrete_increment as plain_increment
from gpcbench.control.kernel_cache import KernelCache
from gpcbench.control.linearize import batch_of, difference_coefficients, evaluator, tangent_linearization
from gpcbench.control.model import ControllerModel, RobotModel
from gpcbench.robot import SlidingStar

__all__ = ["KERNELS", "SampleModel", "compile_kernel", "kernel"]

Array = NDArray[np.float64]

_HERE = Path(__file__).resolve().parent
#: A read-only a1 = 0 (f(y, 0) = 0, eq. 12) shared by the compiled path's models.
_ZERO_A1 = np.zeros((3, 3))
_ZERO_A1.setflags(write=False)


def _signatures(mod: Any = None) -> dict[str, tuple[Any, ...]]:
    """Numba argument types of each kernel of :mod:`~gpcbench.control.sample_kernel`.

    The matrices that may be views (the series' A and B, the state) of any layout, the buffers
    C-contiguous.
    """
    import numba

    typeof: Any = numba.typeof
    f8, c1, c2, c3 = numba.float64, typeof(np.zeros(1)), typeof(np.zeros((1, 1))), typeof(np.zeros((1, 1, 1)))
    a1, a2 = c1.copy(layout="A"), c2.copy(layout="A")
    return {
        "linearization": (c1, a1, f8, c2, c2),
        "series_sum": (c3, c1, c2, f8, c2, c1),
        "discrete_increment": (a2, a2, a2, a2, f8),
        "markov_table": (a2, a2, a2, c3, c3, c3),
    }


#: The model stages' kernel module and its cache (:class:`~gpcbench.control.kernel_cache.KernelCache`):
#: the linearization kernel compiles the functions of these files too, and numba checks only the
#: kernel's own file, so a cache older than any of them is not used (and is rebuilt by :func:`compile_kernel`).
KERNELS = KernelCache("gpcbench.control.sample_kernel", _signatures, "sample_kernel.linearization-*.nbi",
                      (_HERE / "linearize.py", _HERE.parent / "robot" / "kinematics.py",
                       _HERE.parent / "robot" / "dynamics.py"))


#: The model stages' kernel module loaded from numba's cache, or None; never compiles.
kernel = KERNELS.load


#: Compile the kernels into numba's on-disk cache (or load them); the seconds (``make install``).
compile_kernel = KERNELS.compile


class SampleModel:
    """Linearize, compose and discretize the controller model at a state, every sample.

    Parameters
    ----------
    model : ControllerModel
        ÿ = f(y, ẏ) + g(y) u with ``ny`` outputs and ``nu`` inputs.
    dt : float
        Sample time δ [s].
    incremental : bool
        Incremental variant (state [y, ẏ, ÿ], input ũ) or absolute ([y, ẏ], input u).
    linearization : {"difference", "tangent"}
        The paper's difference linearization or the tangent (Jacobian) one.
    discretization : {"series", "zoh"}
        Truncated exponential series (``series_order`` terms) or the exact matrix exponential.
    series_order : int
        Highest power of the series.
    kappa : float
        Relative step of the difference linearization [-].
    discrete_increment : bool
        Incremental variant only: the step u(k) = u(k-1) + δ ũ held over the sample (state
        [y, ẏ, ÿ⁻]) instead of the paper's ũ held over it.
    compiled : bool, optional
        Run the stages as the compiled kernels when numba's cache holds them (default True;
        False: the same functions uncompiled, no numba import).

    Attributes
    ----------
    nx : int
        Model state size.
    C : (ny, nx) ndarray
        Output matrix y = C x.
    """

    def __init__(self, model: ControllerModel, dt: float, incremental: bool, linearization: str,
                 discretization: str, series_order: int, kappa: float, discrete_increment: bool,
                 compiled: bool = True) -> None:
        ny, nu = model.ny, model.nu
        self.model, self.dt, self.ny, self.nu = model, dt, ny, nu
        self.linearization, self.discretization, self.kappa = linearization, discretization, kappa
        # State layout: absolute [y, ẏ] (+ constant 1 for the tangent remainder),
        # incremental [y, ẏ, ÿ]; Ac, Bc are views into the augmented [[Ac, Bc], [0, 0]]
        # that both discretization methods use.
        self._ss = StateSpace(ny, nu, incremental, affine=linearization == "tangent")
        self.nx = self._ss.nx
        self.C = self._ss.C
        self._series = SeriesEvaluator(self.nx, nu, series_order)
        # The discrete increment: [y, ẏ] under a held acceleration, then the [y, ẏ, ÿ⁻] form.
        self._discrete = incremental and discrete_increment
        if self._discrete:
            self._ss2 = StateSpace(ny, ny, False)
            self._series2 = SeriesEvaluator(2 * ny, ny, series_order)
            self._eye = np.eye(ny)
            self._a12 = np.empty((ny, 2 * ny))
        self._drift = evaluator(model.drift, ny, finite=False)
        # The whole velocity path of the difference linearization in one call: the model's
        # drift_batch (RobotModel: M(y) factored once) or a loop over its drift.
        batch = getattr(model, "drift_batch", None)
        self._drift_batch = batch if callable(batch) else batch_of(self._drift)
        #: (a1, a2, g, d) of the last :meth:`run` (buffers, overwritten by the next), None before.
        self.last: tuple[Array, Array, Array, Array | None] | None = None
        # The compiled linearization stage (:mod:`~gpcbench.control.sample_kernel`): the Sliding
        # Star's own drift and g with drive inputs, when numba's cache holds it.
        # The compiled stages (:mod:`~gpcbench.control.sample_kernel`) when numba's cache holds
        # them: the series and the discrete increment for every model, the linearization for
        # the Sliding Star's own drift and g with drive inputs.
        self.kernels = kernel() if compiled else None
        self._increment = plain_increment if self.kernels is None else self.kernels.discrete_increment
        self._kernel: Any = None  # the compiled linearization, or None
        if self.kernels is not None:
            self._series.kernel = self.kernels.series_sum
            if self._discrete:
                self._series2.kernel = self.kernels.series_sum
            if (linearization == "difference" and type(model) is RobotModel and model.inputs == "drives"
                    and type(model.robot) is SlidingStar):
                self._kernel = self.kernels.linearization
                r = model.robot
                self._geom = np.array([r._a, r._b, r._mp, r._ir, r._md])
                self._a2, self._g = np.empty((ny, ny)), np.empty((ny, nu))

    def coefficients(self, y: Array, ydot: Array) -> tuple[Array, Array, Array | None]:
        """Return a1, a2 (ny, ny) [1/s², 1/s] and the tangent remainder d (ny,) or None at (y, ẏ)."""
        if self.linearization == "difference":
            a1, a2 = difference_coefficients(self._drift_batch, self._drift, y, ydot, self.kappa)
            return a1, a2, None
        return tangent_linearization(self.model.drift, y, ydot)

    def run(self, xa: Array) -> tuple[Array, Array, Array, tuple[float, float, float, float]]:
        """Return (x, A, B, clock readings) of the discrete model at the checked state `xa`.

        x (nx,) is the model state, A (nx, nx) and B (nx, nu) x(k+1) = A x(k) + B u(k) over one
        sample; the clock readings (perf_counter, s) bracket linearization, composition and
        discretization. x, A and B may be buffers, overwritten by the next call.
        """
        ny, nu = self.ny, self.nu
        clock = time.perf_counter

        # Linearization of the drift at the current state (eqs. 4-12); the compiled stage
        # also evaluates g(y) (the same pose factor), else the composition does.
        t0 = clock()
        kern = self._kernel
        if kern is not None and kern(self._geom, xa, self.kappa, self._a2, self._g):
            a1, a2, g, d = _ZERO_A1, self._a2, self._g, None
            t1 = clock()
        else:
            y = xa[:ny].copy()
            a1, a2, d = self.coefficients(y, xa[ny : 2 * ny].copy())
            t1 = clock()
            # Shape only (a non-finite g shows up as a non-finite cost); a float ndarray of the
            # right shape, the model's usual answer, skips the checker.
            g = self.model.input_matrix(y)
            if type(g) is not np.ndarray or g.shape != (ny, nu) or g.dtype != np.float64:
                g = check_array("model.input_matrix(y)", g, (ny, nu), finite=False)

        # Model composition: the continuous model (eq. 14 / 21-22).
        self.last = (a1, a2, g, d)
        if self._discrete:
            self._ss2.compose(a1, a2, self._eye)
            self._a12[:, :ny], self._a12[:, ny:] = a1, a2
        else:
            self._ss.compose(a1, a2, g, d)
        x = self._ss.set_state(xa)
        t2 = clock()

        # Discretization (eq. 15).
        if self._discrete:
            A2, B2 = discretize_augmented(self._series2, self._ss2.aug, self.dt, self.discretization)
            A, B = self._increment(A2, B2, self._a12, g, self.dt)
        else:
            A, B = discretize_augmented(self._series, self._ss.aug, self.dt, self.discretization)
        t3 = clock()
        return x, A, B, (t0, t1, t2, t3)
