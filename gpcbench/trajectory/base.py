"""The reference-trajectory base class w(t) = [x, z, ψ] and the timing laws the generators share.

A :class:`Trajectory` is a pose path in the vertical x–z plane with its time derivatives,
evaluated at arbitrary times. Before ``t = 0`` it holds its start pose and after
``t = duration`` its end pose, at rest. Units: positions [m], angle ψ [rad], time [s];
derivatives accordingly. Bad arguments raise ``ValueError`` (shapes: ``DimensionError``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_int, check_real

__all__ = ["Derivs", "Trajectory"]

Array = NDArray[np.float64]

# ---------------------------------------------------------------------------------------------
# argument checks: one checker (gpcbench._validate), named for the rule


def _positive(name: str, value: float) -> float:
    return check_real(name, value, lo=0.0, lo_open=True)


def _nonnegative(name: str, value: float) -> float:
    return check_real(name, value, lo=0.0)


def _finite(name: str, value: float) -> float:
    return check_real(name, value)


def _vector(name: str, value: ArrayLike, size: int) -> Array:
    return check_array(name, value, (size,)).copy()


def _smoothstep(t: Array, duration: float) -> tuple[Array, Array, Array, Array]:
    """Quintic timing law s(t) = 10τ³ − 15τ⁴ + 6τ⁵, τ = t/duration, and ds/dt, d²s/dt², d³s/dt³."""
    tau = t / duration
    s = tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))
    s1 = 30.0 * tau**2 * (1.0 - tau) ** 2 / duration
    s2 = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / duration**2
    s3 = 60.0 * (1.0 - 6.0 * tau + 6.0 * tau**2) / duration**3
    return s, s1, s2, s3


def _sin_chain(
    amplitude: float, p0: Array, p1: Array, p2: Array, p3: Array
) -> tuple[Array, Array, Array, Array]:
    """amplitude·sin(φ(t)) and its first three time derivatives from φ, φ', φ'', φ'''."""
    sn, cs = np.sin(p0), np.cos(p0)
    return (
        amplitude * sn,
        amplitude * cs * p1,
        amplitude * (cs * p2 - sn * p1**2),
        amplitude * (cs * p3 - 3.0 * sn * p1 * p2 - cs * p1**3),
    )


Derivs = tuple[Array, Array, Array, Array]


def _stack(x: Derivs, z: Derivs, psi: Derivs) -> Derivs:
    """Per-coordinate (value, d/dt, d²/dt², d³/dt³) to per-derivative (m, 3) arrays."""
    pos, vel, acc, jerk = (np.stack([x[i], z[i], psi[i]], axis=-1) for i in range(4))
    return pos, vel, acc, jerk


# ---------------------------------------------------------------------------------------------
# base class


class Trajectory(ABC):
    """A pose reference w(t) = [x, z, ψ] with its derivatives, held constant after its end.

    Parameters
    ----------
    duration : float > 0
        Time at which the motion ends [s].
    hold : float >= 0, optional
        Time to stay at the end pose after ``duration`` [s]. Only informational: the
        trajectory holds its end pose for ever; the simulation length is
        :attr:`total_time` = ``duration + hold`` by convention.

    Notes
    -----
    Subclasses implement :meth:`_profile` on ``0 <= t <= duration``; the base class does the
    clipping, the hold (``t < 0`` gives the start pose, ``t > duration`` the end pose, both at
    rest) and the shape handling.
    """

    #: Time at which the motion ends [s].
    duration: float
    #: Time to stay at the end pose after the motion [s] (informational).
    hold: float

    def __init__(self, duration: float, hold: float = 0.0) -> None:
        self.duration = _positive("duration", duration)
        self.hold = _nonnegative("hold", hold)

    @abstractmethod
    def _profile(self, t: Array) -> tuple[Array, Array, Array, Array]:
        """Position, velocity, acceleration, jerk, each (m, 3), at times (m,) in [0, duration]."""

    def _all(self, t: ArrayLike) -> tuple[Array, Array, Array, Array]:
        """Evaluate the four derivatives with clipping, hold and scalar handling."""
        arr = np.asarray(t, dtype=float)
        if arr.ndim > 1:
            arr = check_array("t", arr, (None,))  # raises: expected (n,) (or a scalar)
        if not np.all(np.isfinite(arr)):
            raise ValueError("t must be finite (no NaN or inf)")
        flat = np.atleast_1d(arr)
        pos, vel, acc, jerk = self._profile(np.clip(flat, 0.0, self.duration))
        # outside [0, duration] the reference is held at rest
        outside = (flat < 0.0) | (flat > self.duration)
        if np.any(outside):
            vel[outside] = 0.0
            acc[outside] = 0.0
            jerk[outside] = 0.0
        if arr.ndim == 0:
            return pos[0], vel[0], acc[0], jerk[0]
        return pos, vel, acc, jerk

    def evaluate(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """Pose, velocity and acceleration at the times ``t``.

        Parameters
        ----------
        t : float or (n,) array_like
            Times [s]; any finite value. ``t < 0`` gives the start pose, ``t > duration``
            the end pose, both with zero velocity and acceleration.

        Returns
        -------
        pos : (n, 3) ndarray
            [x, z, ψ] in [m, m, rad]; shape (3,) for a scalar ``t``.
        vel : (n, 3) ndarray
            [ẋ, ż, ψ̇] in [m/s, m/s, rad/s]; shape (3,) for a scalar ``t``.
        acc : (n, 3) ndarray
            [ẍ, z̈, ψ̈] in [m/s², m/s², rad/s²]; shape (3,) for a scalar ``t``.
        """
        pos, vel, acc, _ = self._all(t)
        return pos, vel, acc

    def jerk(self, t: ArrayLike) -> Array:
        """Third time derivative of the pose, (n, 3) [m/s³, m/s³, rad/s³] (zero in the hold)."""
        return self._all(t)[3]

    def preview(self, t0: float, dt: float, n: int) -> Array:
        """Future reference positions w(k+1), …, w(k+n) for a predictive controller.

        Parameters
        ----------
        t0 : float
            Current time t(k) [s].
        dt : float > 0
            Sample time [s].
        n : int >= 1
            Number of samples (the prediction horizon N).

        Returns
        -------
        (n, 3) ndarray
            Positions at ``t0 + dt, t0 + 2 dt, …, t0 + n dt``.
        """
        t0 = _finite("t0", t0)
        dt = _positive("dt", dt)
        n = check_int("n", n, 1)
        return self._all(t0 + dt * np.arange(1, n + 1))[0]

    @property
    def start(self) -> Array:
        """Start pose [x, z, ψ], (3,) [m, m, rad]."""
        return self._all(0.0)[0]

    @property
    def end(self) -> Array:
        """End pose [x, z, ψ], (3,) [m, m, rad]."""
        return self._all(self.duration)[0]

    @property
    def total_time(self) -> float:
        """Motion plus hold, ``duration + hold`` [s]."""
        return self.duration + self.hold

    def sample(
        self, dt: float, t_end: float | None = None
    ) -> tuple[Array, Array, Array, Array]:
        """Evaluate on the grid 0, dt, 2 dt, … up to and including ``t_end``.

        Parameters
        ----------
        dt : float > 0
            Grid step [s].
        t_end : float >= 0, optional
            Last time [s]; default :attr:`total_time`. If it is not a multiple of ``dt`` the
            grid ends with a shorter step at ``t_end``.

        Returns
        -------
        t : (m,) ndarray
            Times [s], ``t[0] = 0`` and ``t[-1] = t_end``.
        pos, vel, acc : (m, 3) ndarray
            As :meth:`evaluate`.
        """
        dt = _positive("dt", dt)
        t_end = self.total_time if t_end is None else _nonnegative("t_end", t_end)
        steps = int(math.floor(t_end / dt + 1e-9))
        t: Array = dt * np.arange(steps + 1, dtype=float)
        if t_end - t[-1] > 1e-9 * dt:
            t = np.append(t, t_end)
        else:
            t[-1] = t_end
        pos, vel, acc = self.evaluate(t)
        return t, pos, vel, acc

    def bounds(self, dt: float = 0.01) -> tuple[Array, Array]:
        """Smallest and largest pose over the motion, for workspace checks.

        Parameters
        ----------
        dt : float > 0, optional
            Sampling step [s]. The bounds are taken over samples (including both ends), so
            they can miss an interior extremum by at most about ``dt²·max|ẅ|/8``.

        Returns
        -------
        lower, upper : (3,) ndarray
            Componentwise min and max of [x, z, ψ] in [m, m, rad].
        """
        _, pos, _, _ = self.sample(dt, self.duration)
        return pos.min(axis=0), pos.max(axis=0)

    def _fields(self) -> dict[str, object]:
        return {"duration": self.duration, "hold": self.hold}

    def __repr__(self) -> str:
        def fmt(v: object) -> str:
            return repr(v.tolist()) if isinstance(v, np.ndarray) else repr(v)

        args = ", ".join(f"{k}={fmt(v)}" for k, v in self._fields().items())
        return f"{type(self).__name__}({args})"


