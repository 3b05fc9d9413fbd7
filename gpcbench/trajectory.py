"""Reference trajectories w(t) = [x, z, ψ] for the Sliding Star and planned-trajectory files.

A :class:`Trajectory` is a pose path in the vertical x–z plane with its time derivatives,
evaluated at arbitrary times. Before ``t = 0`` it holds its start pose and after
``t = duration`` its end pose, at rest. Generators whose motion follows the quintic timing
law (:class:`SCurve`, :class:`Line`, :class:`Point`, :class:`Circle`) start and end with zero
velocity and acceleration, so the hold is continuous up to the acceleration.
:class:`FileTrajectory` interpolates samples, e.g. the CSV that the planner writes with
:func:`write_trajectory_csv`.

Units: positions [m], angle ψ [rad], time [s]; derivatives accordingly.
"""

from __future__ import annotations

import csv
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench.errors import ConfigError

if TYPE_CHECKING:  # scipy.interpolate costs ~0.3 s to import: only FileTrajectory needs it
    from scipy.interpolate import BPoly, CubicHermiteSpline, CubicSpline

__all__ = [
    "CSV_COLUMNS",
    "Circle",
    "FileTrajectory",
    "Line",
    "Point",
    "SCurve",
    "Trajectory",
    "write_trajectory_csv",
]

Array = NDArray[np.float64]

#: Columns of a trajectory CSV, in the order :func:`write_trajectory_csv` writes them.
CSV_COLUMNS = ("t", "x", "z", "psi", "vx", "vz", "omega", "ax", "az", "alpha")
_POS_COLUMNS = ("x", "z", "psi")
_VEL_COLUMNS = ("vx", "vz", "omega")
_ACC_COLUMNS = ("ax", "az", "alpha")


# ---------------------------------------------------------------------------------------------
# argument checks (ConfigError is a ValueError)


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ConfigError(f"{name} must be finite and > 0 (found {value!r})")
    return value


def _nonnegative(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value >= 0.0):
        raise ConfigError(f"{name} must be finite and >= 0 (found {value!r})")
    return value


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{name} must be finite (found {value!r})")
    return value


def _vector(name: str, value: ArrayLike, size: int) -> Array:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise ConfigError(f"{name}: expected shape ({size},) but found {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite (found {arr.tolist()})")
    return arr.copy()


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
            raise ConfigError(f"t: expected a scalar or shape (n,) but found {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ConfigError("t must be finite")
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
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ConfigError(f"n must be an integer >= 1 (found {n!r})")
        return self._all(t0 + dt * np.arange(1, int(n) + 1))[0]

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


# ---------------------------------------------------------------------------------------------
# analytic generators


class SCurve(Trajectory):
    """The "S" test trajectory of plant.md §9.7.

    Parameters
    ----------
    duration : float > 0, optional
        Motion time T [s].
    amplitude : float, optional
        Half-width A of the S in x [m].
    z_start : float, optional
        Start height z₀ [m].
    height : float, optional
        Rise h in z over the motion [m] (end height ``z_start + height``).
    x_center : float, optional
        Centre x_c of the S in x [m].
    rotation_amplitude : float, optional
        Peak platform rotation R [rad], reached at mid-motion.
    hold : float >= 0, optional
        See :class:`Trajectory`.

    Notes
    -----
    With s(t) = 10τ³ − 15τ⁴ + 6τ⁵, τ = t/T::

        x = x_c + A·sin(π(s − ½)),   z = z₀ + h·s,   ψ = R·sin(π s)

    The derivatives follow analytically by the chain rule. The defaults (T = 4 s,
    A = 0.08 m, z from −0.10 to +0.10 m, R = 5°) stay inside |x|, |z| <= 0.12 m, |ψ| <= 10°.
    """

    def __init__(
        self,
        duration: float = 4.0,
        amplitude: float = 0.08,
        z_start: float = -0.10,
        height: float = 0.20,
        x_center: float = 0.0,
        rotation_amplitude: float = math.radians(5.0),
        *,
        hold: float = 0.0,
    ) -> None:
        super().__init__(duration, hold)
        self.amplitude = _finite("amplitude", amplitude)
        self.z_start = _finite("z_start", z_start)
        self.height = _finite("height", height)
        self.x_center = _finite("x_center", x_center)
        self.rotation_amplitude = _finite("rotation_amplitude", rotation_amplitude)

    def _profile(self, t: Array) -> tuple[Array, Array, Array, Array]:
        s, s1, s2, s3 = _smoothstep(t, self.duration)
        pi = math.pi
        x = _sin_chain(self.amplitude, pi * (s - 0.5), pi * s1, pi * s2, pi * s3)
        psi = _sin_chain(self.rotation_amplitude, pi * s, pi * s1, pi * s2, pi * s3)
        z = (self.z_start + self.height * s, self.height * s1, self.height * s2, self.height * s3)
        pos, vel, acc, jerk = _stack(x, z, psi)
        pos[:, 0] += self.x_center
        return pos, vel, acc, jerk

    def _fields(self) -> dict[str, object]:
        return {
            "duration": self.duration,
            "amplitude": self.amplitude,
            "z_start": self.z_start,
            "height": self.height,
            "x_center": self.x_center,
            "rotation_amplitude": self.rotation_amplitude,
            "hold": self.hold,
        }


class Line(Trajectory):
    """Straight segment in pose space from ``start`` to ``end`` with quintic timing.

    Parameters
    ----------
    start, end : (3,) array_like
        Start and end poses [x, z, ψ] in [m, m, rad].
    duration : float > 0, optional
        Motion time T [s].
    hold : float >= 0, optional
        See :class:`Trajectory`.

    Notes
    -----
    w(t) = start + (end − start)·s(t), s = 10τ³ − 15τ⁴ + 6τ⁵, τ = t/T. All three
    coordinates (including ψ) move along the segment together, so the path in the x–z plane
    is straight; the peak speed is 15/8·|end − start|/T at t = T/2.
    """

    def __init__(
        self, start: ArrayLike, end: ArrayLike, duration: float = 2.0, *, hold: float = 0.0
    ) -> None:
        super().__init__(duration, hold)
        self._start = _vector("start", start, 3)
        self._end = _vector("end", end, 3)

    def _profile(self, t: Array) -> tuple[Array, Array, Array, Array]:
        s, s1, s2, s3 = _smoothstep(t, self.duration)
        delta = self._end - self._start
        return (
            self._start + s[:, None] * delta,
            s1[:, None] * delta,
            s2[:, None] * delta,
            s3[:, None] * delta,
        )

    def _fields(self) -> dict[str, object]:
        return {"start": self._start, "end": self._end, "duration": self.duration,
                "hold": self.hold}


class Point(Line):
    """Point-to-point move to ``target``: a :class:`Line` whose start defaults to home.

    Parameters
    ----------
    target : (3,) array_like
        End pose [x, z, ψ] in [m, m, rad].
    start : (3,) array_like, optional
        Start pose; default the home pose [0, 0, 0].
    duration : float > 0, optional
        Motion time T [s].
    hold : float >= 0, optional
        See :class:`Trajectory`.

    Notes
    -----
    Identical to ``Line(start, target, duration)``; the name matches the config's
    ``trajectory.type: point`` ("go to this pose and stay there").
    """

    def __init__(
        self,
        target: ArrayLike,
        *,
        start: ArrayLike | None = None,
        duration: float = 2.0,
        hold: float = 0.0,
    ) -> None:
        target = _vector("target", target, 3)
        start = np.zeros(3) if start is None else _vector("start", start, 3)
        super().__init__(start, target, duration, hold=hold)

    @property
    def target(self) -> Array:
        """End pose [x, z, ψ], (3,) [m, m, rad]."""
        return self._end.copy()

    def _fields(self) -> dict[str, object]:
        return {"target": self._end, "start": self._start, "duration": self.duration,
                "hold": self.hold}


class Circle(Trajectory):
    """Circle (or arc) in the x–z plane with quintic timing of the angle.

    Parameters
    ----------
    center : (2,) array_like, optional
        Centre (x_c, z_c) [m].
    radius : float > 0, optional
        Radius r [m].
    revolutions : float, optional
        Number of turns n_r; positive is counter-clockwise (from +x towards +z), negative
        clockwise, fractions give an arc.
    start_angle : float, optional
        Angle θ₀ of the start point, measured from +x towards +z [rad].
    rotation_amplitude : float, optional
        Peak platform rotation R [rad], reached at mid-motion.
    duration : float > 0, optional
        Motion time T [s].
    hold : float >= 0, optional
        See :class:`Trajectory`.

    Notes
    -----
    θ(t) = θ₀ + 2π n_r s(t) with the quintic s, so the motion starts and ends at rest::

        x = x_c + r cos θ,   z = z_c + r sin θ,   ψ = R sin(π s)

    ψ follows the S-curve's law (zero at both ends) whatever the number of turns. The start
    pose is on the circle, not at the centre: approach it first if the robot is elsewhere.
    """

    def __init__(
        self,
        center: ArrayLike = (0.0, 0.0),
        radius: float = 0.05,
        revolutions: float = 1.0,
        start_angle: float = 0.0,
        rotation_amplitude: float = 0.0,
        duration: float = 4.0,
        *,
        hold: float = 0.0,
    ) -> None:
        super().__init__(duration, hold)
        self.center = _vector("center", center, 2)
        self.radius = _positive("radius", radius)
        self.revolutions = _finite("revolutions", revolutions)
        self.start_angle = _finite("start_angle", start_angle)
        self.rotation_amplitude = _finite("rotation_amplitude", rotation_amplitude)

    def _profile(self, t: Array) -> tuple[Array, Array, Array, Array]:
        s, s1, s2, s3 = _smoothstep(t, self.duration)
        k = 2.0 * math.pi * self.revolutions
        theta = self.start_angle + k * s
        # cos θ = sin(θ + π/2)
        x = _sin_chain(self.radius, theta + 0.5 * math.pi, k * s1, k * s2, k * s3)
        z = _sin_chain(self.radius, theta, k * s1, k * s2, k * s3)
        pi = math.pi
        psi = _sin_chain(self.rotation_amplitude, pi * s, pi * s1, pi * s2, pi * s3)
        pos, vel, acc, jerk = _stack(x, z, psi)
        pos[:, :2] += self.center
        return pos, vel, acc, jerk

    def _fields(self) -> dict[str, object]:
        return {
            "center": self.center,
            "radius": self.radius,
            "revolutions": self.revolutions,
            "start_angle": self.start_angle,
            "rotation_amplitude": self.rotation_amplitude,
            "duration": self.duration,
            "hold": self.hold,
        }


# ---------------------------------------------------------------------------------------------
# sampled trajectories and their CSV files


class FileTrajectory(Trajectory):
    """Interpolated samples, e.g. a planned trajectory read from CSV.

    Parameters
    ----------
    t : (m,) array_like
        Sample times [s], finite, >= 0 and strictly increasing, m >= 2. They are used as
        they are: before ``t[0]`` the first pose is held at rest, ``duration = t[-1]``.
    pos : (m, 3) array_like
        Poses [x, z, ψ] [m, m, rad].
    vel : (m, 3) array_like, optional
        Velocities [m/s, m/s, rad/s]. If given, the interpolant is a Hermite spline
        through positions and velocities.
    acc : (m, 3) array_like, optional
        Accelerations [m/s², m/s², rad/s²]; only together with ``vel``.
    hold : float >= 0, optional
        See :class:`Trajectory`.
    extra : mapping of str to (m,) array_like, optional
        Further columns (e.g. planned drive coordinates q1..q4 and forces F1..F4), kept
        unchanged in :attr:`extra`; not interpolated.
    source : str or path, optional
        Where the samples came from; used in error messages and :func:`repr`.

    Notes
    -----
    Interpolation (:attr:`interpolation`):

    - ``"quintic-hermite"`` with ``vel`` and ``acc``: ``scipy.interpolate.BPoly``
      ``from_derivatives`` through (pos, vel, acc) at each sample; C² and exact in all three.
    - ``"cubic-hermite"`` with ``vel`` only: ``scipy.interpolate.CubicHermiteSpline``; C¹,
      the acceleration is the spline's (piecewise linear, may jump at samples).
    - ``"cubic-spline"`` otherwise: ``scipy.interpolate.CubicSpline`` (not-a-knot); C².

    Velocity, acceleration and jerk are always derivatives of the one interpolant, so they
    are mutually consistent. On [t[0], t[-1]] the interpolant is returned (including the
    file's velocities at the first and last sample); outside it the first or last pose is
    held at rest.
    """

    def __init__(
        self,
        t: ArrayLike,
        pos: ArrayLike,
        vel: ArrayLike | None = None,
        acc: ArrayLike | None = None,
        *,
        hold: float = 0.0,
        extra: Mapping[str, ArrayLike] | None = None,
        source: str | PathLike[str] | None = None,
    ) -> None:
        where = f"{source}" if source is not None else "FileTrajectory"
        t_arr = np.asarray(t, dtype=float)
        if t_arr.ndim != 1 or t_arr.size < 2:
            raise ConfigError(
                f"{where}: t must have shape (m,) with m >= 2 samples (found {t_arr.shape})"
            )
        m = t_arr.size
        arrays = {"t": t_arr}
        for name, value in (("pos", pos), ("vel", vel), ("acc", acc)):
            if value is None:
                continue
            arr = np.asarray(value, dtype=float)
            if arr.shape != (m, 3):
                raise ConfigError(f"{where}: {name}: expected shape ({m}, 3) but found {arr.shape}")
            arrays[name] = arr
        if acc is not None and vel is None:
            raise ConfigError(f"{where}: acc needs vel (accelerations without velocities)")
        for name, arr in arrays.items():
            if not np.all(np.isfinite(arr)):
                raise ConfigError(f"{where}: {name} must be finite")
        if t_arr[0] < 0.0:
            raise ConfigError(f"{where}: t must start at >= 0 s (found t[0] = {t_arr[0]!r})")
        steps = np.diff(t_arr)
        if np.any(steps <= 0.0):
            i = int(np.argmax(steps <= 0.0)) + 1
            raise ConfigError(
                f"{where}: t must be strictly increasing "
                f"(t[{i}] = {t_arr[i]!r} after t[{i - 1}] = {t_arr[i - 1]!r})"
            )
        super().__init__(float(t_arr[-1]), hold)
        self.source = source
        self.t = t_arr.copy()
        self.pos = arrays["pos"].copy()
        self.vel = arrays["vel"].copy() if "vel" in arrays else None
        self.acc = arrays["acc"].copy() if "acc" in arrays else None
        self.extra: dict[str, Array] = {}
        for name, value in (extra or {}).items():
            col = np.asarray(value, dtype=float)
            if col.shape != (m,):
                raise ConfigError(f"{where}: extra[{name!r}]: expected shape ({m},) but found "
                                  f"{col.shape}")
            self.extra[str(name)] = col.copy()

        from scipy.interpolate import BPoly, CubicHermiteSpline, CubicSpline

        spline: CubicSpline | CubicHermiteSpline | BPoly
        if self.vel is not None and self.acc is not None:
            self.interpolation = "quintic-hermite"
            spline = BPoly.from_derivatives(self.t, np.stack([self.pos, self.vel, self.acc], 1))
        elif self.vel is not None:
            self.interpolation = "cubic-hermite"
            spline = CubicHermiteSpline(self.t, self.pos, self.vel, axis=0)
        else:
            self.interpolation = "cubic-spline"
            spline = CubicSpline(self.t, self.pos, axis=0)
        self._splines = [spline] + [spline.derivative(k) for k in (1, 2, 3)]

    @classmethod
    def from_csv(cls, path: str | PathLike[str], *, hold: float = 0.0) -> FileTrajectory:
        """Read a trajectory CSV (the format of :func:`write_trajectory_csv`).

        Parameters
        ----------
        path : str or path
            CSV file: one header row naming the columns, then one row per sample. Required
            columns ``t, x, z, psi``; optional ``vx, vz, omega`` (all three) and
            ``ax, az, alpha`` (all three, only with the velocities); any other column goes to
            :attr:`extra`. Blank lines and lines starting with ``#`` are skipped.
        hold : float >= 0, optional
            See :class:`Trajectory`.

        Returns
        -------
        FileTrajectory

        Raises
        ------
        ValueError
            (:class:`gpcbench.errors.ConfigError`) naming the file and the problem: empty
            file, missing or duplicate column, unparsable or non-finite value, fewer than
            2 rows, ``t`` not strictly increasing, incomplete velocity/acceleration set.
        """
        where = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"{where}: cannot read trajectory file ({exc.strerror})") from exc
        numbered = [
            (no, line)
            for no, line in enumerate(text.splitlines(), start=1)
            if line.strip() and not line.lstrip().startswith("#")
        ]
        if not numbered:
            raise ConfigError(f"{where}: file is empty (expected a header row with t, x, z, psi)")
        rows = list(csv.reader(line for _, line in numbered))
        header = [name.strip() for name in rows[0]]
        seen: set[str] = set()
        for name in header:
            if name in seen:
                raise ConfigError(f"{where}: column {name!r} appears twice")
            seen.add(name)
        for name in ("t", *_POS_COLUMNS):
            if name not in seen:
                raise ConfigError(
                    f"{where}: column {name!r} missing (found columns: {', '.join(header)})"
                )
        for group in (_VEL_COLUMNS, _ACC_COLUMNS):
            present = [c for c in group if c in seen]
            if present and len(present) < 3:
                missing = next(c for c in group if c not in seen)
                raise ConfigError(f"{where}: column {missing!r} missing "
                                  f"(columns {', '.join(group)} go together)")
        if _ACC_COLUMNS[0] in seen and _VEL_COLUMNS[0] not in seen:
            raise ConfigError(f"{where}: columns ax, az, alpha need vx, vz, omega")

        data = np.empty((len(rows) - 1, len(header)))
        for i, row in enumerate(rows[1:]):
            line_no = numbered[i + 1][0]
            if len(row) != len(header):
                raise ConfigError(
                    f"{where}: line {line_no} has {len(row)} fields, expected {len(header)}"
                )
            for j, field in enumerate(row):
                try:
                    data[i, j] = float(field)
                except ValueError:
                    raise ConfigError(
                        f"{where}: line {line_no}, column {header[j]!r}: "
                        f"cannot parse {field.strip()!r} as a number"
                    ) from None
        if data.shape[0] < 2:
            raise ConfigError(f"{where}: needs at least 2 data rows, found {data.shape[0]}")

        col = {name: data[:, j] for j, name in enumerate(header)}
        used = [c for c in CSV_COLUMNS if c in col]
        for name in used:
            bad = ~np.isfinite(col[name])
            if np.any(bad):
                i = int(np.argmax(bad))
                raise ConfigError(f"{where}: line {numbered[i + 1][0]}, column {name!r} is not "
                                  f"finite ({col[name][i]!r})")
        steps = np.diff(col["t"])
        if np.any(steps <= 0.0):
            i = int(np.argmax(steps <= 0.0)) + 1
            raise ConfigError(
                f"{where}: column 't' is not strictly increasing at line {numbered[i + 1][0]} "
                f"({col['t'][i]!r} after {col['t'][i - 1]!r})"
            )

        def block(names: tuple[str, ...]) -> Array | None:
            return np.column_stack([col[c] for c in names]) if names[0] in col else None

        return cls(
            col["t"],
            np.column_stack([col[c] for c in _POS_COLUMNS]),
            block(_VEL_COLUMNS),
            block(_ACC_COLUMNS),
            hold=hold,
            extra={name: col[name] for name in header if name not in CSV_COLUMNS},
            source=path,
        )

    def _profile(self, t: Array) -> tuple[Array, Array, Array, Array]:
        tt = np.maximum(t, self.t[0])
        pos, vel, acc, jerk = (np.asarray(sp(tt), dtype=float) for sp in self._splines)
        # before the first sample the first pose is held at rest
        before = t < self.t[0]
        vel[before] = acc[before] = jerk[before] = 0.0
        return pos, vel, acc, jerk

    def _fields(self) -> dict[str, object]:
        return {
            "source": str(self.source) if self.source is not None else None,
            "samples": self.t.size,
            "duration": self.duration,
            "interpolation": self.interpolation,
            "hold": self.hold,
        }


def write_trajectory_csv(
    path: str | PathLike[str],
    t: ArrayLike,
    pos: ArrayLike,
    vel: ArrayLike | None = None,
    acc: ArrayLike | None = None,
    extra: Mapping[str, ArrayLike] | None = None,
) -> None:
    """Write samples in the planner's trajectory CSV format.

    Parameters
    ----------
    path : str or path
        File to write (overwritten).
    t : (m,) array_like
        Sample times [s], finite, >= 0 and strictly increasing, m >= 2.
    pos : (m, 3) array_like
        Poses [x, z, ψ] [m, m, rad], written as columns ``x, z, psi``.
    vel : (m, 3) array_like, optional
        Velocities, columns ``vx, vz, omega`` [m/s, m/s, rad/s].
    acc : (m, 3) array_like, optional
        Accelerations, columns ``ax, az, alpha`` [m/s², m/s², rad/s²]; only with ``vel``.
    extra : mapping of str to (m,) array_like, optional
        Further columns in the given order after the standard ones, e.g. ``q1..q4`` [m]
        and ``F1..F4`` [N]. Names must not clash with the standard columns.

    Notes
    -----
    One header row, comma separated, values formatted ``%.12g`` (relative rounding
    < 1e-12). :meth:`FileTrajectory.from_csv` reads the file back.
    """
    # validate through the same checks the reader applies
    traj = FileTrajectory(t, pos, vel, acc, extra=extra, source=f"write_trajectory_csv({path})")
    columns: list[str] = ["t", *_POS_COLUMNS]
    blocks = [np.asarray(t, dtype=float)[:, None], traj.pos]
    if traj.vel is not None:
        columns += _VEL_COLUMNS
        blocks.append(traj.vel)
    if traj.acc is not None:
        columns += _ACC_COLUMNS
        blocks.append(traj.acc)
    for name, col in traj.extra.items():
        if name in CSV_COLUMNS or name in columns:
            raise ConfigError(f"extra: column name {name!r} clashes with a standard column")
        if not name or any(c in name for c in ',"\n\r#') or name != name.strip():
            raise ConfigError(f"extra: column name {name!r} must be non-empty, without "
                              "surrounding spaces, commas, quotes, '#' or newlines")
        columns.append(name)
        blocks.append(col[:, None])
    np.savetxt(
        path, np.hstack(blocks), fmt="%.12g", delimiter=",", header=",".join(columns), comments=""
    )
