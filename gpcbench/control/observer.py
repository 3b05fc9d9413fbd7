"""Steady-state Kalman filter for the extended state [y, ẏ, ÿ] from position measurements.

The incremental GPC (paper eqs. 18-22) needs the extended state X̃ = [y, ẏ, ÿ],
"computed by state observer (Anderson and Moore, 1979)". This observer uses no
model of the robot: every axis is a triple integrator (position, velocity,
acceleration) driven by white jerk. A constant unmodelled force therefore shows
up in the estimated acceleration (≈ 0 at rest), which is what makes the
incremental GPC offset-free (reference/gpc.md §5.4).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_int, check_real

__all__ = ["KalmanObserver", "triple_integrator"]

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


class KalmanObserver:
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
    >>> obs = KalmanObserver(1, 0.02)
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
        np.matmul(self.A, post, out=self._prior)
        return post.reshape(-1).copy()
