"""Model-free observers of [y, ẏ, ÿ]: the triple-integrator Kalman filter and the true-state oracle.

The incremental GPC (paper eqs. 18-22) needs the extended state X̃ = [y, ẏ, ÿ],
"computed by state observer (Anderson and Moore, 1979)". This observer uses no
model of the robot: every axis is a triple integrator (position, velocity,
acceleration) driven by white jerk. A constant unmodelled force therefore shows
up in the estimated acceleration (≈ 0 at rest), which is what makes the
incremental GPC offset-free (reference/gpc.md §5.4). The model-based observer with an explicit
disturbance is :class:`~gpcbench.control.estimator.DisturbanceObserver`; :class:`TrueStateObserver`
hands the controller the true state (an oracle, for comparisons).

Every observer has the loop's interface: ``reset(y0)``, ``step(y_meas) -> x̂ (3·ny,)``,
``update(force)`` (the drive forces sent for the sample, after ``step``), ``prediction`` and
``restore(memory)`` (its whole memory, for the linear analysis) and ``poles``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_int, check_real

__all__ = ["KalmanObserver", "TripleIntegratorObserver", "TrueStateObserver", "observer_report", "triple_integrator"]

Array = NDArray[np.float64]


def triple_integrator(dt: float) -> tuple[Array, Array, Array]:
    """Discrete triple integrator of one axis under piecewise-constant jerk.

    Parameters
    ----------
    dt : float > 0
        Sample time δ [s].

    Returns
    -------
    A : (3, 3) ndarray
        ``[[1, δ, δ²/2], [0, 1, δ], [0, 0, 1]]`` for the state [pos, vel, acc].
    Gamma : (3,) ndarray
        Jerk input vector ``[δ³/6, δ²/2, δ]``.
    H : (1, 3) ndarray
        Measurement row ``[1, 0, 0]`` (position).
    """
    dt = check_real("dt", dt, lo=0.0, lo_open=True, unit="s")
    A = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    gamma = np.array([dt**3 / 6, dt * dt / 2, dt])
    return A, gamma, np.array([[1.0, 0.0, 0.0]])


def _axis_gain(dt: float, sigma_m: float, sigma_j: float) -> tuple[Array, Array]:
    """Steady-state filter gain K (3,) and a-priori covariance P (3, 3) of one axis.

    The DARE is solved in the scaled coordinates x_s = diag(1, δ, δ²) x / σm, in
    which A has O(1) entries and R = 1; unscaled, Q and R span ~20 decades.
    """
    A_s = np.array([[1.0, 1.0, 0.5], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])
    gamma_s = (sigma_j * dt**3 / sigma_m) * np.array([1.0 / 6.0, 0.5, 1.0])
    Q_s = np.outer(gamma_s, gamma_s)
    H = np.array([[1.0, 0.0, 0.0]])
    P_s = scipy.linalg.solve_discrete_are(A_s.T, H.T, Q_s, np.eye(1))
    K_s = P_s[:, 0] / (P_s[0, 0] + 1.0)
    scale = np.array([1.0, 1.0 / dt, 1.0 / dt**2])
    K = scale * K_s
    P = (sigma_m**2) * (scale[:, None] * P_s * scale[None, :])
    return K, P


class TripleIntegratorObserver:
    """Per-axis steady-state Kalman filter on the triple integrator (pos, vel, acc).

    Parameters
    ----------
    ny : int >= 1
        Number of measured outputs (axes), e.g. 3 for [x, z, ψ].
    dt : float > 0
        Sample time δ [s].
    measurement_std : float or (ny,) array_like, > 0, optional
        Standard deviation σm of the position measurement noise [m or rad]
        (default 1.5e-6, about the encoder quantization).
    jerk_std : float or (ny,) array_like, > 0, optional
        Standard deviation σj of the piecewise-constant white jerk driving each
        axis [m/s³ or rad/s³] (default 1e3). Larger values give a faster,
        noisier filter.

    Raises
    ------
    DimensionError
        (a ``ValueError``) for a standard deviation of the wrong shape.
    ValueError
        Naming any other invalid argument.

    Notes
    -----
    Per axis: ``x(k+1) = A x(k) + Γ j(k)``, ``y(k) = H x(k) + v(k)`` with
    ``A = [[1, δ, δ²/2], [0, 1, δ], [0, 0, 1]]``, ``Γ = [δ³/6, δ²/2, δ]``,
    ``E[j²] = σj²``, ``E[v²] = σm²`` (:func:`triple_integrator`). The a-priori
    covariance P solves the discrete algebraic Riccati equation
    (``scipy.linalg.solve_discrete_are``, computed once in scaled coordinates);
    the filter gain is ``K = P Hᵀ (H P Hᵀ + σm²)⁻¹``. The predictor gain of
    ``control.dlqe(A, Γ, H, σj², σm²)`` equals ``A K``.

    :meth:`step` returns the a-posteriori (filtered) estimate at the current
    sample, ``x̂(k|k) = x̂(k|k-1) + K (y(k) - H x̂(k|k-1))``, and then predicts
    ``x̂(k+1|k) = A x̂(k|k)``. The observer uses no model of the robot and no
    input, which makes the incremental GPC offset-free (paper eqs. 18-22).

    Examples
    --------
    >>> import numpy as np
    >>> obs = TripleIntegratorObserver(1, 0.02)
    >>> obs.reset([0.0])
    >>> for k in range(200):
    ...     x_hat = obs.step([0.5 * 2.0 * (0.02 * k) ** 2])   # constant 2 m/s²
    >>> round(float(x_hat[2]), 6)
    2.0
    """

    def __init__(
        self,
        ny: int,
        dt: float,
        measurement_std: ArrayLike = 1.5e-6,
        jerk_std: ArrayLike = 1e3,
    ) -> None:
        self.ny = check_int("ny", ny, 1)
        self.dt = check_real("dt", dt, lo=0.0, lo_open=True, unit="s")
        self.measurement_std = self._std("measurement_std", measurement_std)
        self.jerk_std = self._std("jerk_std", jerk_std)
        self.A, self.Gamma, self.H = triple_integrator(self.dt)
        gains, covs = {}, {}
        for sm, sj in set(zip(self.measurement_std, self.jerk_std, strict=True)):
            gains[sm, sj], covs[sm, sj] = _axis_gain(self.dt, sm, sj)
        pairs = list(zip(self.measurement_std, self.jerk_std, strict=True))
        #: (3, ny) filter gains, column i for axis i (rows: pos, vel, acc).
        self.gain = np.stack([gains[p] for p in pairs], axis=1)
        #: (ny, 3, 3) steady-state a-priori error covariances.
        self.covariance = np.stack([covs[p] for p in pairs], axis=0)
        self._prior = np.zeros((3, self.ny))
        self._post = np.zeros((3, self.ny))

    def _std(self, name: str, value: ArrayLike) -> Array:
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 0:
            arr = np.full(self.ny, float(arr))
        arr = check_array(name, arr, (self.ny,))
        if (arr <= 0).any():
            raise ValueError(f"{name} must be > 0, got {value!r}")
        return arr

    def reset(self, y0: ArrayLike, ydot0: ArrayLike | None = None, yddot0: ArrayLike | None = None) -> None:
        """Set the predicted state for the next :meth:`step`.

        Parameters
        ----------
        y0 : (ny,) array_like
            Initial position estimate [m, rad].
        ydot0 : (ny,) array_like, optional
            Initial velocity estimate [m/s, rad/s] (default zeros).
        yddot0 : (ny,) array_like, optional
            Initial acceleration estimate [m/s², rad/s²] (default zeros).
        """
        self._prior[0] = check_array("y0", y0, (self.ny,))
        self._prior[1] = 0.0 if ydot0 is None else check_array("ydot0", ydot0, (self.ny,))
        self._prior[2] = 0.0 if yddot0 is None else check_array("yddot0", yddot0, (self.ny,))
        self._post[:] = self._prior

    @property
    def state(self) -> Array:
        """(3·ny,) ndarray: the last filtered estimate [y, ẏ, ÿ] (copy)."""
        return self._post.reshape(-1).copy()

    @property
    def prediction(self) -> Array:
        """(3·ny,) ndarray: the predicted state [y, ẏ, ÿ] for the next :meth:`step` (copy).

        It is the observer's whole memory: ``reset(*prediction.reshape(3, ny))`` restores it.
        """
        return self._prior.reshape(-1).copy()

    def step(self, y_meas: ArrayLike) -> Array:
        """Correct with one position measurement and predict to the next sample.

        Parameters
        ----------
        y_meas : (ny,) array_like
            Measured positions y(k) [m, rad].

        Returns
        -------
        (3·ny,) ndarray
            Filtered estimate x̂(k|k) ordered [y (ny), ẏ (ny), ÿ (ny)].
        """
        y = check_array("y_meas", y_meas, (self.ny,))
        post = self._post
        np.multiply(self.gain, y - self._prior[0], out=post)
        post += self._prior
        self.A.dot(post, out=self._prior)  # (ndarray.dot: a third of matmul's call overhead here)
        return post.reshape(-1).copy()

    def update(self, force: ArrayLike) -> None:
        """Take the drive forces sent for this sample: unused (the filter knows no model)."""

    def restore(self, memory: ArrayLike) -> None:
        """Set the memory :attr:`prediction` returned, shape (3·ny,)."""
        mem = check_array("memory", memory, (3 * self.ny,)).reshape(3, self.ny)
        self.reset(mem[0], mem[1], mem[2])

    @property
    def poles(self) -> NDArray[np.complex128]:
        """Eigenvalues of the error dynamics A (I - K H) of every axis, (3·ny,) complex."""
        eye = np.eye(3)
        return np.concatenate([np.linalg.eigvals(self.A @ (eye - np.outer(self.gain[:, i], self.H[0])))
                               for i in range(self.ny)]).astype(np.complex128)

    @property
    def design(self) -> tuple[Array, Array, Array]:
        """The whole filter as one model: A (3ny, 3ny), gain K (3ny, ny), C (ny, 3ny), state [y, ẏ, ÿ]."""
        ny = self.ny
        A: Array = np.asarray(np.kron(self.A, np.eye(ny)), dtype=np.float64)
        K = np.zeros((3 * ny, ny))
        for i in range(3):
            K[i * ny : (i + 1) * ny] = np.diag(self.gain[i])
        C = np.zeros((ny, 3 * ny))
        C[:, :ny] = np.eye(ny)
        return A, K, C


#: The old name of :class:`TripleIntegratorObserver` (``observer.type: kalman``).
KalmanObserver = TripleIntegratorObserver


class TrueStateObserver:
    """An oracle: the true [y, ẏ, ÿ] of the plant instead of an estimate (for comparisons).

    Parameters
    ----------
    ny : int >= 1
        Degrees of freedom.
    dt : float > 0
        Sample time [s].
    truth : callable
        ``truth() -> (y, ẏ)``: the true pose and velocity at the sample [m, rad, m/s, rad/s].

    Notes
    -----
    ÿ is the mean acceleration over the last sample, (ẏ(k) - ẏ(k-1)) / t_s (zero at the first).

    Examples
    --------
    >>> import numpy as np
    >>> obs = TrueStateObserver(1, 0.1, lambda: (np.array([1.0]), np.array([2.0])))
    >>> obs.reset([0.0])
    >>> obs.step([0.0]).tolist()
    [1.0, 2.0, 0.0]
    """

    def __init__(self, ny: int, dt: float, truth: Callable[[], tuple[ArrayLike, ArrayLike]]) -> None:
        self.ny = check_int("ny", ny, 1)
        self.dt = check_real("dt", dt, lo=0.0, lo_open=True, unit="s")
        self.truth = truth
        self._v_prev: Array | None = None

    def reset(self, y0: ArrayLike, ydot0: ArrayLike | None = None, yddot0: ArrayLike | None = None) -> None:
        """Forget the previous velocity (the arguments are not needed: the truth is read)."""
        self._v_prev = None

    def step(self, y_meas: ArrayLike) -> Array:
        """Return the true [y, ẏ, ÿ] (3·ny,); `y_meas` is ignored."""
        y, v = (check_array(name, a, (self.ny,)) for name, a in zip(("y", "ydot"), self.truth(), strict=True))
        acc = np.zeros(self.ny) if self._v_prev is None else (v - self._v_prev) / self.dt
        self._v_prev = v.copy()
        return np.concatenate([y, v, acc])

    def update(self, force: ArrayLike) -> None:
        """Unused: the truth comes from the plant."""

    @property
    def poles(self) -> NDArray[np.complex128]:
        """No estimation error dynamics: an empty array."""
        return np.zeros(0, dtype=np.complex128)


def observer_report(observer: object, dt: float, n_steps: int = 200) -> dict[str, float | None]:
    """Poles and disturbance-step response of an observer: the ``observer`` section of metrics.json.

    Parameters
    ----------
    observer : object
        An observer with ``poles`` and, for the response, ``design`` = (A, K, C) with the state
        [y, ẏ, third] (third: the acceleration of the triple integrator, the disturbance
        acceleration of the model-based observer).
    dt : float > 0
        Sample time [s].
    n_steps : int, optional
        Samples of the step response (default 200).

    Returns
    -------
    dict
        ``poles_abs_max`` (largest modulus of the error dynamics, [-]; None without any), and the
        response of the x estimate of the third state to a unit step of it (the controller's input
        known): ``step_settling_ms`` (until it stays within 5 %) and ``step_overshoot_pct`` [%];
        None for the oracle.

    Examples
    --------
    >>> r = observer_report(TripleIntegratorObserver(1, 0.02), 0.02)
    >>> round(r["poles_abs_max"], 3), r["step_overshoot_pct"] > 10
    (0.268, True)
    """
    dt = check_real("dt", dt, lo=0.0, lo_open=True, unit="s")
    poles = np.asarray(getattr(observer, "poles", np.zeros(0)))
    out: dict[str, float | None] = {"poles_abs_max": float(np.abs(poles).max()) if poles.size else None,
                                    "step_settling_ms": None, "step_overshoot_pct": None}
    design = getattr(observer, "design", None)
    if design is None:
        return out
    A, K, C = design
    ny = C.shape[0]
    truth = np.zeros(A.shape[0])
    truth[2 * ny] = 1.0  # a unit step of the third state of axis 0 at k = 0
    prior = np.zeros(A.shape[0])
    response = np.empty(n_steps)
    for k in range(n_steps):
        post = prior + K @ (C @ truth - C @ prior)
        response[k] = post[2 * ny]
        prior, truth = A @ post, A @ truth
        truth[2 * ny] = 1.0
    outside = np.flatnonzero(np.abs(response - 1.0) > 0.05)
    settled = 0 if outside.size == 0 else int(outside[-1]) + 1
    out["step_settling_ms"] = 1e3 * dt * settled if settled < n_steps else None
    out["step_overshoot_pct"] = 100.0 * max(float(response.max()) - 1.0, 0.0)
    return out
