"""Per-drive PSD (discrete PID) control: the baseline the predictive controllers are compared with.

Four independent loops, one per drive coordinate q_i, each a positional PSD
("proporcionálně – sumačně – derivační") controller with a filtered derivative and the
back-calculation anti-windup of Píša's ``rpi_simple_dc_servo`` (gpc.md §7). There is no
model: gravity and friction are taken up by the integrators.

Units: drive coordinates [m], forces [N], times [s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_int, check_real, format_shape
from gpcbench.errors import DimensionError

__all__ = ["PSDController", "PSDStep", "default_psd_gains"]

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PSDStep:
    """What one :meth:`PSDController.step` computed.

    Attributes
    ----------
    force : (n,) ndarray
        Drive forces to apply, clamped to ±max_force [N].
    unclamped : (n,) ndarray
        Commanded forces before the clamp, P + I + D + feed-forward [N].
    saturated : (n,) ndarray of bool
        True where the clamp was active (``unclamped != force``).
    integral : (n,) ndarray
        Integral sum after the anti-windup correction [N].
    derivative : (n,) ndarray
        Filtered derivative term D(k) [N].
    error : (n,) ndarray
        Control error e(k) = q_ref − q_meas [m].
    """

    force: Array
    unclamped: Array
    saturated: NDArray[np.bool_]
    integral: Array
    derivative: Array
    error: Array


def _per_drive(
    name: str,
    value: ArrayLike,
    n: int,
    *,
    lower: float,
    strict: bool,
    allow_inf: bool,
    rule: str,
) -> Array:
    """Broadcast a scalar or (n,) parameter to (n,) and check its range."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    elif arr.shape != (n,):
        raise DimensionError(f"{name}: expected a scalar or ({n},), got {format_shape(arr.shape)}")
    ok = (arr > lower) if strict else (arr >= lower)
    ok &= ~np.isnan(arr)
    if not allow_inf:
        ok &= np.isfinite(arr)
    if not np.all(ok):
        raise ValueError(f"{name} must be {rule}, got {arr.tolist()}")
    return arr.copy()


class PSDController:
    """Independent positional PSD loops with filtered derivative and anti-windup.

    Parameters
    ----------
    dt : float > 0
        Sample time T [s].
    gain : float or (n,) array_like, > 0
        Proportional gain K_p [N/m].
    integral_time : float or (n,) array_like, > 0, or None
        Integral time T_i [s]. ``None`` or ``inf`` (per drive) disables the I term; 0 is
        rejected (it would mean an infinite integral gain).
    derivative_time : float or (n,) array_like, >= 0
        Derivative time T_d [s]; 0 disables the D term.
    derivative_filter : float or (n,) array_like, > 0
        Derivative filter ratio N_f (the filter pole is at N_f/T_d); ``inf`` gives the
        unfiltered difference K_p T_d/T·(e(k) − e(k−1)).
    max_force : float or (n,) array_like, > 0
        Output saturation ±F_max [N]; ``inf`` disables the clamp (and so the anti-windup).
    n : int >= 1
        Number of drives.
    feedforward : float or (n,) array_like, optional
        Constant force added to every output before the clamp, e.g. a static gravity share
        [N]. Default 0.
    anti_windup : bool, optional
        Apply the back-calculation (default True). False is there to show what it prevents.

    Raises
    ------
    DimensionError
        (a ``ValueError``) for a per-drive parameter that is neither a scalar nor (n,).
    ValueError
        Naming any other invalid argument.

    Notes
    -----
    Per drive, with e(k) = q_ref(k) − q_meas(k) (gpc.md §7)::

        P(k) = K_p e(k)
        I(k) = I(k−1) + K_p (T/T_i) e(k)
        D(k) = T_d/(T_d + N_f T)·D(k−1) + K_p T_d N_f/(T_d + N_f T)·(e(k) − e(k−1))
        v(k) = P(k) + I(k) + D(k) + F_ff
        F(k) = clip(v(k), −F_max, F_max),   I(k) ← I(k) − (v(k) − F(k))

    D is the backward-Euler discretization of K_p T_d s/(1 + T_d s/N_f). On the first step
    after construction or :meth:`reset`, e(k−1) = e(k), so a nonzero initial error gives no
    derivative kick. The back-calculation is Píša's (``i_sum -= action - act_max``): while
    saturated the integral is reset so that the command sits exactly on the limit, so it
    cannot wind up, and the output leaves the limit as soon as the error starts to fall.
    The whole excess goes into the integral, including the part due to P and D: under a
    long saturation I settles at ±F_max − P − D (bounded, but of either sign), and a step
    in the error that saturates the other way through the D term charges I with that kick.

    Examples
    --------
    >>> ctrl = PSDController(0.02, n=1, derivative_time=0.0, max_force=100.0)
    >>> out = ctrl.step([0.01], [0.0])          # 10 mm error: P = 50 N, I = 6.25 N
    >>> round(float(out.force[0]), 6), bool(out.saturated[0])
    (56.25, False)
    """

    def __init__(
        self,
        dt: float,
        *,
        gain: ArrayLike = 5.0e3,
        integral_time: ArrayLike | None = 0.16,
        derivative_time: ArrayLike = 0.064,
        derivative_filter: ArrayLike = 10.0,
        max_force: ArrayLike = 160.0,
        n: int = 4,
        feedforward: ArrayLike | None = None,
        anti_windup: bool = True,
    ) -> None:
        dt = check_real("dt", dt, lo=0.0, lo_open=True, unit="s")
        n = check_int("n", n, 1)
        self.dt = dt
        self.n = n
        self.anti_windup = bool(anti_windup)
        self.gain = _per_drive("gain", gain, n, lower=0.0, strict=True, allow_inf=False,
                               rule="finite and > 0")
        self.integral_time = _per_drive(
            "integral_time", math.inf if integral_time is None else integral_time, n,
            lower=0.0, strict=True, allow_inf=True,
            rule="> 0, or None/inf to disable the I term",
        )
        self.derivative_time = _per_drive("derivative_time", derivative_time, n, lower=0.0,
                                          strict=False, allow_inf=False,
                                          rule="finite and >= 0 (0 disables the D term)")
        self.derivative_filter = _per_drive("derivative_filter", derivative_filter, n,
                                            lower=0.0, strict=True, allow_inf=True,
                                            rule="> 0 (inf for no filter)")
        self.max_force = _per_drive("max_force", max_force, n, lower=0.0, strict=True,
                                    allow_inf=True, rule="> 0 (inf for no limit)")
        self.feedforward = (
            np.zeros(n)
            if feedforward is None
            else _per_drive("feedforward", feedforward, n, lower=-math.inf, strict=False,
                            allow_inf=False, rule="finite")
        )

        # I increment per unit error; 0 where T_i = inf
        self._ki = self.gain * dt / self.integral_time
        # D filter pole and gain; N_f = inf is the plain difference
        td, nf = self.derivative_time, self.derivative_filter
        unfiltered = np.isinf(nf)
        nf_finite = np.where(unfiltered, 1.0, nf)
        denom = td + nf_finite * dt
        self._ad = np.where(unfiltered, 0.0, td / denom)
        self._bd = np.where(unfiltered, self.gain * td / dt, self.gain * td * nf_finite / denom)
        self.reset()

    def reset(self) -> None:
        """Clear the integral sum, the derivative filter and the stored previous error."""
        self._integral = np.zeros(self.n)
        self._derivative = np.zeros(self.n)
        self._error_prev: Array | None = None

    @property
    def integral(self) -> Array:
        """Current integral sum I(k), (n,) [N]."""
        return self._integral.copy()

    def _check(self, name: str, value: ArrayLike) -> Array:
        return check_array(name, value, (self.n,))

    def step(
        self, q_ref: ArrayLike, q_meas: ArrayLike, feedforward: ArrayLike | None = None
    ) -> PSDStep:
        """Compute the drive forces for one sample.

        Parameters
        ----------
        q_ref : (n,) array_like
            Reference drive coordinates, IK(w(k)) [m].
        q_meas : (n,) array_like
            Measured drive coordinates (encoders) [m].
        feedforward : (n,) array_like, optional
            Extra force for this sample, added to the constant feed-forward before the
            clamp [N].

        Returns
        -------
        PSDStep
            Clamped forces, the command before the clamp, saturation flags and the states.
        """
        error = self._check("q_ref", q_ref) - self._check("q_meas", q_meas)
        ff = self.feedforward
        if feedforward is not None:
            ff = ff + self._check("feedforward", feedforward)
        # no derivative kick on the first sample
        error_prev = error if self._error_prev is None else self._error_prev

        self._integral = self._integral + self._ki * error
        self._derivative = self._ad * self._derivative + self._bd * (error - error_prev)
        action = self.gain * error + self._integral + self._derivative + ff
        force = np.clip(action, -self.max_force, self.max_force)
        saturated = action != force
        if self.anti_windup:
            # back-calculation: the integral absorbs the excess so the command sits on the limit
            self._integral = self._integral - (action - force)
        self._error_prev = error
        return PSDStep(
            force=force,
            unclamped=action,
            saturated=saturated,
            integral=self._integral.copy(),
            derivative=self._derivative.copy(),
            error=error,
        )

    def __repr__(self) -> str:
        def fmt(a: Array) -> str:
            return repr(float(a[0])) if np.all(a == a[0]) else repr(a.tolist())

        return (
            f"PSDController(dt={self.dt!r}, gain={fmt(self.gain)}, "
            f"integral_time={fmt(self.integral_time)}, "
            f"derivative_time={fmt(self.derivative_time)}, "
            f"derivative_filter={fmt(self.derivative_filter)}, "
            f"max_force={fmt(self.max_force)}, n={self.n}, anti_windup={self.anti_windup})"
        )


def default_psd_gains(
    effective_mass: float = 8.0, bandwidth_hz: float = 4.0, damping: float = 0.8
) -> dict[str, float]:
    """PSD tuning from an effective drive mass and a closed-loop bandwidth (gpc.md §7).

    Parameters
    ----------
    effective_mass : float > 0
        Mass m seen by one drive: drive mass plus its share of the platform [kg].
    bandwidth_hz : float > 0
        Closed-loop bandwidth f [Hz]; ω = 2π f.
    damping : float > 0
        Damping ratio ζ.

    Returns
    -------
    dict
        ``gain`` K_p = m ω² [N/m], ``derivative_time`` T_d = 2ζ/ω [s] and
        ``integral_time`` T_i = 4/ω [s], ready for ``PSDController(dt, **gains)``.

    Notes
    -----
    K_p and K_p T_d place the PD poles of m s² + K_p T_d s + K_p at natural frequency ω
    with damping ζ; T_i = 4/ω puts the integral zero well below ω. The defaults give
    K_p ≈ 5.05e3 N/m, T_d ≈ 0.064 s and T_i ≈ 0.16 s, the :class:`PSDController` defaults.
    """
    values = {"effective_mass": effective_mass, "bandwidth_hz": bandwidth_hz, "damping": damping}
    for name, value in values.items():
        check_real(name, value, lo=0.0, lo_open=True)
    omega = 2.0 * math.pi * float(bandwidth_hz)
    return {
        "gain": float(effective_mass) * omega**2,
        "integral_time": 4.0 / omega,
        "derivative_time": 2.0 * float(damping) / omega,
    }
