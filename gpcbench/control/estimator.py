"""Model-based observer of [y, ẏ] and a generalized-force disturbance (reference/gpc.md §9).

:class:`DisturbanceObserver` predicts with the controller's own linearized model
ÿ = a1 y + a2 ẏ + g(y) u (the a1, a2 and g the GPC computed this sample, discretized under a
zero-order hold) driven by the input the controller actually sent (the commanded drive forces
after the controller's own limit, mapped back to the GPC input), and estimates an explicit
disturbance: an unknown, slowly varying generalized force on the platform, carried as the
acceleration δ = M⁻¹ d it causes. The augmented model

    x⁺ = A x + B u + B_δ δ,  δ⁺ = δ + w_δ,  y = C x + v

is detectable (rank [[I − A, −B_δ], [C, 0]] = 3 ny at rest), so with the integrated input of the
incremental GPC the loop is offset-free for a constant force whatever the weights (Pannocchia &
Rawlings 2003). The steady-state Kalman gain is computed once at the design pose (at rest, where
the difference linearization gives a1 = a2 = 0) with ``scipy.linalg.solve_discrete_are``:

- measurement noise from the sensor model: each encoder reads an integer number of counts q, a
  uniform quantization error of variance q²/12, plus the configured Gaussian noise σ_n (counts);
  through the least-squares forward kinematics R = (q²/12 + σ_n² q²) (JᵀJ)⁻¹;
- process noise from the expected mismatch, both continuous-time intensities mapped to
  accelerations with the design pose's M⁻¹ and discretized exactly over the sample (Van Loan):
  a random walk of the disturbance force, ``disturbance_rate`` [N/√s, N·m/√s] (the force drifts
  by rate·√T over a time T), and a white force, ``force_noise`` [N·√s, N·m·√s] (what the model
  gets wrong from instant to instant: friction, current lag, mass error).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_int, check_real
from gpcbench.control.constrained import actuator_map
from gpcbench.control.discretize import SeriesEvaluator

__all__ = ["DisturbanceObserver", "LinearizedModel", "input_of", "measurement_covariance"]

Array = NDArray[np.float64]
#: ``source(y, ẏ) -> (a1, a2, g, d)``: the continuous linearized model at the filtered state
#: (d the affine remainder of the tangent linearization, or None).
LinearizedModel = Callable[[Array, Array], tuple[Array, Array, Array, "Array | None"]]
#: ``to_input(force, y) -> u``: the GPC input (nu,) whose actuator command is `force` (4,) at y.
InputMap = Callable[[Array, Array], Array]
_SERIES_ORDER = 12


def input_of(model: Any, force: ArrayLike, y: ArrayLike) -> Array:
    """Return the GPC input u whose generalized force equals that of the drive forces `force` at y.

    Parameters
    ----------
    model : ControllerModel
        With ``nu`` and ``to_actuator`` (or ``actuator_map``): F = P u + f0.
    force : (n_act,) array_like
        Drive forces sent [N].
    y : (ny,) array_like
        Pose [m, rad].

    Returns
    -------
    (nu,) ndarray
        ``F - f0`` when P is the identity, else the least-squares ``(PᵀP)⁻¹ Pᵀ (F - f0)``: for the
        minimum-norm distribution P = J (JᵀJ)⁻¹ that is Jᵀ (F - f0), the generalized force of any
        F (also one the limit has bent out of P's range).

    Examples
    --------
    >>> import numpy as np
    >>> class Model:
    ...     nu = 2
    ...     def to_actuator(self, u, y): return np.array([u[0], u[0] + u[1], 1.0])
    >>> input_of(Model(), [1.0, 3.0, 1.0], np.zeros(1)).tolist()
    [1.0, 2.0]
    """
    P, f0 = actuator_map(model, np.asarray(y, dtype=float), int(model.nu))
    rest = np.asarray(force, dtype=float) - f0
    if P is None:
        return rest
    return np.asarray(np.linalg.solve(P.T @ P, P.T @ rest), dtype=np.float64)


def measurement_covariance(jacobian: ArrayLike, resolution: float, noise_counts: float = 0.0) -> Array:
    """Covariance of the forward-kinematics pose from quantized, noisy encoders.

    Parameters
    ----------
    jacobian : (n_q, ny) array_like
        Drive Jacobian J (q̇ = J ẏ) at the pose [-, m/rad].
    resolution : float > 0
        Encoder count at the carriage q [m].
    noise_counts : float >= 0, optional
        Standard deviation of the encoder noise [counts] (default 0).

    Returns
    -------
    (ny, ny) ndarray
        ``(q²/12 + σ_n² q²) (JᵀJ)⁻¹`` [m², m·rad, rad²].

    Examples
    --------
    >>> import numpy as np
    >>> R = measurement_covariance(np.eye(2), 1e-6)
    >>> bool(np.allclose(np.sqrt(np.diag(R)), 1e-6 / np.sqrt(12)))
    True
    """
    J = check_array("jacobian", jacobian, (None, None))
    q = check_real("resolution", resolution, lo=0.0, lo_open=True, unit="m")
    n = check_real("noise_counts", noise_counts, lo=0.0)
    var = q * q / 12.0 + (n * q) ** 2
    return np.asarray(var * np.linalg.inv(J.T @ J), dtype=np.float64)


def _design_gain(dt: float, R: Array, Q_delta: Array, Q_force: Array) -> tuple[Array, Array, Array]:
    """Steady-state filter gain K (3ny, ny), a-priori covariance P and the design A (at rest).

    `Q_delta` and `Q_force` are continuous intensities (of δ̇ and of the white acceleration); the
    covariance over one sample is ``∫ e^{Aτ} Qc e^{Aᵀτ} dτ`` (Van Loan, one ``expm``). The DARE is
    solved in scaled coordinates (positions by σ, velocities by σ/δ, accelerations by σ/δ²) in
    which A has O(1) entries; unscaled the covariances span ~20 decades.
    """
    ny = R.shape[0]
    n = 3 * ny
    Ac = np.zeros((n, n))
    Ac[:ny, ny : 2 * ny] = Ac[ny : 2 * ny, 2 * ny :] = np.eye(ny)
    Qc = np.zeros((n, n))
    Qc[ny : 2 * ny, ny : 2 * ny] = Q_force
    Qc[2 * ny :, 2 * ny :] = Q_delta
    van_loan = np.zeros((2 * n, 2 * n))
    van_loan[:n, :n], van_loan[:n, n:], van_loan[n:, n:] = -Ac, Qc, Ac.T
    E = scipy.linalg.expm(van_loan * dt)
    A = E[n:, n:].T
    Q = A @ E[:n, n:]
    Q = (Q + Q.T) / 2
    C = np.zeros((ny, n))
    C[:, :ny] = np.eye(ny)
    sigma = np.sqrt(np.diag(R))
    s = np.concatenate([sigma, sigma / dt, sigma / dt**2])
    A_s = A * (1.0 / s)[:, None] * s[None, :]
    P_s = scipy.linalg.solve_discrete_are(A_s.T, (C * s[None, :]).T, Q / np.outer(s, s), R)
    P = P_s * np.outer(s, s)
    K = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    return K, P, A


class DisturbanceObserver:
    """Kalman filter on the controller's linearized model with a generalized-force disturbance.

    Parameters
    ----------
    ny : int >= 1
        Degrees of freedom (3: x, z, ψ).
    nu : int >= 1
        GPC inputs (4 drive forces or 3 generalized forces).
    dt : float > 0
        Sample time t_s [s].
    model : LinearizedModel
        ``model(y, ẏ) -> (a1, a2, g, d)``: the continuous linearized model at the filtered state
        (the GPC's own, see :meth:`gpcbench.control.gpc.GPCController.linearized`).
    to_input : callable
        ``to_input(force, y) -> u``: the GPC input whose command is the drive-force vector sent.
    measurement_cov : (ny, ny) array_like
        Covariance R of the measured pose (:func:`measurement_covariance`) [m², rad²].
    mass_matrix : (ny, ny) array_like
        Nominal M at the design pose [kg, kg·m²], maps the force noise to accelerations.
    disturbance_rate : float or (ny,) array_like, > 0
        Intensity of the disturbance force's random walk, √(PSD of ḋ) [N/√s, N·m/√s]: over a
        time T the force drifts by about rate·√T.
    force_noise : float or (ny,) array_like, >= 0
        Intensity of a white generalized force, √PSD [N·√s, N·m·√s]: averaged over a time T it
        is about noise/√T.

    Notes
    -----
    :meth:`step` corrects with y(k), ``ẑ(k|k) = ẑ(k|k-1) + K (y(k) - ŷ(k|k-1))`` and returns
    [ŷ, ẏ̂, ÿ̂] with ÿ̂ = a1 ŷ + a2 ẏ̂ + g u(k-1) + δ̂ (the acceleration just before the sample,
    under the previous input: the state of the incremental GPC). :meth:`update` takes the
    drive forces sent for [t_k, t_k+1) and predicts ẑ(k+1|k) with the ZOH discretization of the
    model at ẑ(k|k). The gain K is the steady-state gain of the design model at rest,
    ``K = P Cᵀ (C P Cᵀ + R)⁻¹``; :attr:`poles` are the eigenvalues of its error dynamics
    ``A (I - K C)``.

    Examples
    --------
    A unit mass on one axis, pushed by an unknown constant force of 0.5 N:

    >>> import numpy as np
    >>> lin = lambda y, v: (np.zeros((1, 1)), np.zeros((1, 1)), np.eye(1), None)
    >>> obs = DisturbanceObserver(1, 1, 0.02, lin, lambda f, y: f, [[1e-12]], [[1.0]], 1.0, 0.0)
    >>> obs.reset([0.0])
    >>> y, v = 0.0, 0.0
    >>> for k in range(300):
    ...     x_hat = obs.step([y])
    ...     obs.update(np.zeros(1))
    ...     y, v = y + 0.02 * v + 0.5 * 0.5 * 0.02**2, v + 0.5 * 0.02
    >>> round(float(obs.disturbance[0]), 6)
    0.5
    """

    def __init__(
        self,
        ny: int,
        nu: int,
        dt: float,
        model: LinearizedModel,
        to_input: InputMap,
        measurement_cov: ArrayLike,
        mass_matrix: ArrayLike,
        disturbance_rate: ArrayLike,
        force_noise: ArrayLike,
    ) -> None:
        self.ny = ny = check_int("ny", ny, 1)
        self.nu = nu = check_int("nu", nu, 1)
        self.dt = check_real("dt", dt, lo=0.0, lo_open=True, unit="s")
        self.model, self.to_input = model, to_input
        R = check_array("measurement_cov", measurement_cov, (ny, ny))
        if np.any(np.linalg.eigvalsh((R + R.T) / 2) <= 0):
            raise ValueError("measurement_cov must be symmetric positive definite")
        M = check_array("mass_matrix", mass_matrix, (ny, ny))
        self.disturbance_rate = self._vector("disturbance_rate", disturbance_rate, positive=True)
        self.force_noise = self._vector("force_noise", force_noise, positive=False)
        M_inv = np.linalg.inv(M)
        Q_delta = M_inv @ np.diag(self.disturbance_rate**2) @ M_inv.T
        Q_force = M_inv @ np.diag(self.force_noise**2) @ M_inv.T
        #: (3ny, ny) steady-state filter gain (rows: y, ẏ, δ).
        self.gain, self.covariance, self._A_design = _design_gain(self.dt, R, Q_delta, Q_force)
        self.measurement_cov = R
        n = 2 * ny
        self._series = SeriesEvaluator(n, nu + ny, _SERIES_ORDER)
        self._aug = np.zeros((n + nu + ny, n + nu + ny))
        self._aug[:ny, ny:n] = np.eye(ny)
        self._aug[ny:n, n + nu :] = np.eye(ny)
        self._prior = np.zeros(3 * ny)
        self._post = np.zeros(3 * ny)
        self._a12 = np.zeros((ny, n))  # [a1, a2] of the last prediction
        self._acc_input = np.zeros(ny)  # g u(k-1) (+ d) of the last prediction [m/s², rad/s²]

    def _vector(self, name: str, value: ArrayLike, positive: bool) -> Array:
        arr = np.asarray(value, dtype=float)
        arr = np.full(self.ny, float(arr)) if arr.ndim == 0 else check_array(name, arr, (self.ny,))
        if (arr <= 0).any() if positive else (arr < 0).any():
            raise ValueError(f"{name} must be {'> 0' if positive else '>= 0'}, got {value!r}")
        return arr

    def reset(self, y0: ArrayLike, ydot0: ArrayLike | None = None, disturbance: ArrayLike | None = None) -> None:
        """Set the predicted state for the next :meth:`step`: pose, velocity, δ (default zeros)."""
        ny = self.ny
        self._prior[:ny] = check_array("y0", y0, (ny,))
        self._prior[ny : 2 * ny] = 0.0 if ydot0 is None else check_array("ydot0", ydot0, (ny,))
        self._prior[2 * ny :] = 0.0 if disturbance is None else check_array("disturbance", disturbance, (ny,))
        self._post[:] = self._prior
        self._a12[:] = 0.0
        self._acc_input[:] = 0.0

    @property
    def prediction(self) -> Array:
        """(4·ny,) ndarray: the observer's memory [ŷ, ẏ̂, δ̂ (k+1|k), g u(k)] (copy); see :meth:`restore`."""
        return np.concatenate([self._prior, self._acc_input])

    def restore(self, memory: ArrayLike) -> None:
        """Set the memory :attr:`prediction` returned (the model coefficients a1, a2 are kept)."""
        mem = check_array("memory", memory, (4 * self.ny,))
        self._prior[:] = mem[: 3 * self.ny]
        self._acc_input[:] = mem[3 * self.ny :]

    @property
    def disturbance(self) -> Array:
        """(ny,) ndarray: the filtered disturbance acceleration δ̂ = M⁻¹ d̂ [m/s², rad/s²] (copy)."""
        return self._post[2 * self.ny :].copy()

    @property
    def poles(self) -> NDArray[np.complex128]:
        """Eigenvalues of the design error dynamics A (I - K C), (3·ny,) complex."""
        ny = self.ny
        KC = np.zeros((3 * ny, 3 * ny))
        KC[:, :ny] = self.gain
        return np.asarray(np.linalg.eigvals(self._A_design @ (np.eye(3 * ny) - KC)), dtype=np.complex128)

    @property
    def design(self) -> tuple[Array, Array, Array]:
        """The design model at rest (A (3ny, 3ny), the gain K (3ny, ny), C (ny, 3ny))."""
        ny = self.ny
        C = np.zeros((ny, 3 * ny))
        C[:, :ny] = np.eye(ny)
        return self._A_design.copy(), self.gain.copy(), C

    def step(self, y_meas: ArrayLike) -> Array:
        """Correct with the measured pose y(k) and return [ŷ, ẏ̂, ÿ̂] (3·ny,)."""
        ny = self.ny
        y = check_array("y_meas", y_meas, (ny,))
        post = self._post
        np.matmul(self.gain, y - self._prior[:ny], out=post)
        post += self._prior
        out = np.empty(3 * ny)
        out[: 2 * ny] = post[: 2 * ny]
        out[2 * ny :] = self._a12 @ post[: 2 * ny] + self._acc_input + post[2 * ny :]
        return out

    def update(self, force: ArrayLike) -> None:
        """Predict to the next sample under the drive forces sent for this one (4,) [N]."""
        ny, nu, n = self.ny, self.nu, 2 * self.ny
        post = self._post
        y, v = post[:ny].copy(), post[ny:n].copy()
        a1, a2, g, d = self.model(y, v)
        u = self.to_input(np.asarray(force, dtype=float), y)
        aug = self._aug
        aug[ny:n, :ny] = a1
        aug[ny:n, ny:n] = a2
        aug[ny:n, n : n + nu] = g
        A, B = self._series.run(aug, self.dt)
        accel = post[n:] if d is None else post[n:] + d
        self._prior[:n] = A @ post[:n] + B[:, :nu] @ u + B[:, nu:] @ accel
        self._prior[n:] = post[n:]
        self._a12[:, :ny], self._a12[:, ny:] = a1, a2
        self._acc_input = g @ u if d is None else g @ u + d
