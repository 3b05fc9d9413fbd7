"""Analytic reference generators: the S test trajectory, straight lines, point-to-point moves, circles.

Every generator follows the quintic timing law, so it starts and ends with zero velocity and
acceleration and the hold after it is continuous up to the acceleration.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from gpcbench.trajectory.base import (
    Array,
    Trajectory,
    _finite,
    _positive,
    _sin_chain,
    _smoothstep,
    _stack,
    _vector,
)

__all__ = ["Circle", "Line", "Point", "SCurve"]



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


