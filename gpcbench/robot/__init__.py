"""Geometry and rigid-body dynamics of the Sliding Star (4-PRP, redundantly actuated).

The platform pose is ``y = [x, z, psi]`` (centre position [m], z up, and rotation
about the plane normal [rad]); the drive coordinates ``q`` (4,) are the carriage
positions along their guides [m]: drives 1 and 2 on the vertical guides x = -a and
x = +a (moving in z), drives 3 and 4 on the horizontal guides z = +b and z = -b
(moving in x). Four drives for three degrees of freedom: one degree of redundancy.

Everything here follows ``reference/plant.md`` §9 (closed-form IK, Jacobian and
J'y', Gauss-Newton forward kinematics, the reduced Lagrange equations)::

    M(y) y'' + c(y, y') + G(y) = J(y)^T F + Q_ext

with ``M = M_p + m_d J^T J``, ``c = m_d J^T (J' y')`` and gravity ``G``. The
public methods take and return numpy arrays; the dynamics run on a scalar float
kernel (:meth:`SlidingStar._accelerations`) because the arrays are so small
that numpy's per-call overhead would dominate the plant simulation.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["RobotParameters", "SlidingStar"]

#: Default workspace half-widths (|x| [m], |z| [m], |psi| [rad]), plant.md §2.3.
DEFAULT_WORKSPACE = (0.12, 0.12, math.radians(10.0))
_ZERO4 = (0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class RobotParameters:
    """Geometry and mass properties of one Sliding Star (plant.md §2.3, all SI).

    Attributes
    ----------
    a : float > 0
        Half-distance of the vertical guides, at x = +-a [m].
    b : float > 0
        Half-distance of the horizontal guides, at z = +-b [m].
    platform_mass : float > 0
        m_p, platform (hub + 4 arms) mass [kg].
    platform_inertia : float >= 0
        I_p, platform inertia about its centre [kg m^2].
    sleeve_inertia : float >= 0
        I_s, inertia of each of the 4 pivoting sleeves; they rotate with psi [kg m^2].
    carriage_mass : float >= 0
        m_c, carriage + sleeve mass of each drive [kg].
    motor_inertia : float >= 0
        J_m, motor rotor inertia [kg m^2].
    gear_ratio : float > 0
        i, gear ratio motor : screw [-].
    screw_lead : float > 0
        h, screw lead [m/rev].
    screw_inertia : float >= 0
        J_s, screw inertia [kg m^2].
    gravity : float >= 0
        g, gravitational acceleration [m/s^2]; acts along -z.
    vertical : bool
        True: the x-z plane is vertical (gravity acts); False: horizontal, no gravity.
    """

    a: float = 0.35
    b: float = 0.35
    platform_mass: float = 3.0
    platform_inertia: float = 0.12
    sleeve_inertia: float = 2e-4
    carriage_mass: float = 0.8
    motor_inertia: float = 1.1e-6
    gear_ratio: float = 3.0
    screw_lead: float = 0.010
    screw_inertia: float = 4.6e-6
    gravity: float = 9.81
    vertical: bool = True

    def __post_init__(self) -> None:
        positive = ("a", "b", "platform_mass", "gear_ratio", "screw_lead")
        for f in fields(self):
            if f.name == "vertical":
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"RobotParameters.{f.name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"RobotParameters.{f.name} must be finite, got {value!r}")
            if f.name in positive and value <= 0:
                raise ValueError(f"RobotParameters.{f.name} must be > 0, got {value!r}")
            if value < 0:
                raise ValueError(f"RobotParameters.{f.name} must be >= 0, got {value!r}")

    @property
    def drive_mass(self) -> float:
        """Drive-space mass per drive m_d = m_c + J_m (2 pi i/h)^2 + J_s (2 pi/h)^2 [kg].

        The carriage plus the rotor and screw inertia reflected to the carriage
        (≈ 6.5 kg with the defaults; the rotor term dominates).
        """
        screw = 2.0 * math.pi / self.screw_lead  # screw angle per carriage travel [rad/m]
        motor = self.gear_ratio * screw
        return self.carriage_mass + self.motor_inertia * motor**2 + self.screw_inertia * screw**2

    @property
    def platform_rotational_inertia(self) -> float:
        """Inertia about psi of the platform and the 4 sleeves, I_p + 4 I_s [kg m^2]."""
        return self.platform_inertia + 4.0 * self.sleeve_inertia


def _vector(value: object, n: int, name: str) -> np.ndarray:
    """Return ``value`` as a finite float array of shape (n,), or raise ValueError."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got shape {arr.shape}")
    # math.isfinite on a handful of floats: ~10x cheaper than np.all(np.isfinite(.)).
    if not all(map(math.isfinite, arr.tolist())):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr


def _solve_arrow(
    d: float, e: float, f: float, g: float, r0: float, r1: float, r2: float
) -> tuple[float, float, float]:
    """Solve [[d, 0, e], [0, d, f], [e, f, g]] u = r for a symmetric positive definite matrix.

    Both M and J^T J have this pattern (their (0, 1) entry is identically zero),
    so a Schur complement on the last unknown is exact and costs a few flops.
    """
    u2 = (r2 - (e * r0 + f * r1) / d) / (g - (e * e + f * f) / d)
    return (r0 - e * u2) / d, (r1 - f * u2) / d, u2


class SlidingStar:
    """Kinematics and dynamics of the Sliding Star in platform coordinates.

    Parameters
    ----------
    params : RobotParameters, optional
        Geometry and mass properties; the defaults are plant.md §2.3.

    Notes
    -----
    Inverse kinematics (plant.md §9.2), with t = tan psi::

        q1 = z - (a + x) t      q2 = z + (a - x) t
        q3 = x - (b - z) t      q4 = x + (b + z) t

    Examples
    --------
    >>> robot = SlidingStar()
    >>> np.round(np.diag(robot.mass_matrix(np.zeros(3))), 2)
    array([16.05, 16.05,  3.32])
    >>> np.round(robot.gravity_drive_forces(np.zeros(3)), 1)
    array([22.6, 22.6,  0. ,  0. ])
    """

    def __init__(self, params: RobotParameters | None = None) -> None:
        if params is None:
            params = RobotParameters()
        if not isinstance(params, RobotParameters):
            raise ValueError(f"params must be a RobotParameters, got {type(params).__name__}")
        self.params = params
        # Plain floats for the scalar kernels (attribute lookups on the frozen
        # dataclass and numpy scalars are both slower in the inner loop).
        self._a = float(params.a)
        self._b = float(params.b)
        self._mp = float(params.platform_mass)
        self._ir = float(params.platform_rotational_inertia)
        self._md = float(params.drive_mass)
        g = float(params.gravity) if params.vertical else 0.0
        self._g_platform = self._mp * g  # weight of the platform [N]
        self._g_carriage = float(params.carriage_mass) * g  # weight of one carriage [N]
        # Null space of J^T is the same for every pose (see null_space).
        n = np.array([self._b, -self._b, -self._a, self._a])
        self._null = n / np.linalg.norm(n)
        # Last pose factored by _pose (M(y) and J(y) terms shared by drift_batch and
        # the controller model's input matrix; see _pose).
        self._pose_key: tuple[float, float, float] | None = None
        self._pose_val: tuple[float, ...] = ()

    def __repr__(self) -> str:
        return f"SlidingStar({self.params!r})"

    # ------------------------------------------------------------------ kinematics
    def _rows(self, x: float, z: float, psi: float) -> tuple[float, float, float, float, float]:
        """Return (t, A1, A2, A3, A4): the pose-dependent entries of J.

        J = [[-t, 1, A1], [-t, 1, A2], [1, t, A3], [1, t, A4]] with A_i the psi column.
        """
        t = math.tan(psi)
        s2 = 1.0 + t * t  # sec^2 psi
        return t, -(self._a + x) * s2, (self._a - x) * s2, -(self._b - z) * s2, (self._b + z) * s2

    def inverse_kinematics(self, y: np.ndarray) -> np.ndarray:
        """Drive positions of a platform pose (closed form, plant.md §9.2).

        Parameters
        ----------
        y : (3,) array_like
            Platform pose [x, z, psi] [m, m, rad].

        Returns
        -------
        q : (4,) ndarray
            Carriage positions along their guides [m].
        """
        x, z, psi = _vector(y, 3, "y").tolist()
        t = math.tan(psi)
        a, b = self._a, self._b
        return np.array([z - (a + x) * t, z + (a - x) * t, x - (b - z) * t, x + (b + z) * t])

    def jacobian(self, y: np.ndarray) -> np.ndarray:
        """Jacobian J = dq/dy of the inverse kinematics.

        Parameters
        ----------
        y : (3,) array_like
            Platform pose [m, m, rad].

        Returns
        -------
        J : (4, 3) ndarray
            Row i is the gradient of q_i; columns in [m/m, m/m, m/rad]. J^T maps
            drive forces [N] to generalized forces [N, N, N m].
        """
        x, z, psi = _vector(y, 3, "y").tolist()
        t, a1, a2, a3, a4 = self._rows(x, z, psi)
        return np.array([[-t, 1.0, a1], [-t, 1.0, a2], [1.0, t, a3], [1.0, t, a4]])

    def _jdot_ydot(
        self, x: float, z: float, psi: float, xd: float, zd: float, psid: float
    ) -> tuple[float, float, float, float]:
        """Scalar J'y' (plant.md §9.2); see :meth:`jacobian_dot_ydot`."""
        t = math.tan(psi)
        s2 = 1.0 + t * t
        w = 2.0 * s2 * psid  # d(s2)/dt = 2 s2 t psid enters every psi column
        k = w * t * psid
        a, b = self._a, self._b
        return (
            -xd * w - (a + x) * k,
            -xd * w + (a - x) * k,
            zd * w - (b - z) * k,
            zd * w + (b + z) * k,
        )

    def jacobian_dot_ydot(self, y: np.ndarray, ydot: np.ndarray) -> np.ndarray:
        """Velocity-product term h(y, y') = J'(y, y') y' of the drive accelerations.

        Parameters
        ----------
        y : (3,) array_like
            Platform pose [m, m, rad].
        ydot : (3,) array_like
            Platform velocity [m/s, m/s, rad/s].

        Returns
        -------
        h : (4,) ndarray
            q'' = J y'' + h [m/s^2].

        Notes
        -----
        With t = tan psi and s2 = sec^2 psi (plant.md §9.2)::

            h1 = -2 x' psi' s2 - 2 (a + x) s2 t psi'^2
            h2 = -2 x' psi' s2 + 2 (a - x) s2 t psi'^2
            h3 = +2 z' psi' s2 - 2 (b - z) s2 t psi'^2
            h4 = +2 z' psi' s2 + 2 (b + z) s2 t psi'^2
        """
        x, z, psi = _vector(y, 3, "y").tolist()
        xd, zd, psid = _vector(ydot, 3, "ydot").tolist()
        return np.array(self._jdot_ydot(x, z, psi, xd, zd, psid))

    def drive_velocity(self, y: np.ndarray, ydot: np.ndarray) -> np.ndarray:
        """Carriage velocities q' = J(y) y' [m/s], shape (4,)."""
        return self.jacobian(y) @ _vector(ydot, 3, "ydot")

    def forward_kinematics(
        self,
        q: np.ndarray,
        y_guess: np.ndarray | None = None,
        tol: float = 1e-13,
        max_iter: int = 30,
    ) -> tuple[np.ndarray, float]:
        """Platform pose from the 4 drive positions, in the least-squares sense.

        Solves min_y ||IK(y) - q|| by Gauss-Newton. With consistent ``q`` the
        residual is zero and convergence is quadratic; with inconsistent ``q``
        (encoder offsets, noise) the result is the least-squares pose.

        Parameters
        ----------
        q : (4,) array_like
            Measured drive positions [m].
        y_guess : (3,) array_like, optional
            Warm start, typically the previous pose [m, m, rad]. Default: the
            closed-form estimate of plant.md §9.3.
        tol : float > 0
            Stop when the largest Gauss-Newton step is at most ``tol`` [m or rad].
        max_iter : int >= 1
            Iteration cap. Reaching it does not raise: check ``residual``.

        Returns
        -------
        y : (3,) ndarray
            Pose [m, m, rad].
        residual : float
            ||IK(y) - q|| [m]: 0 up to rounding for consistent measurements.

        Notes
        -----
        The closed-form start uses the least-squares tan psi of the two pairs,
        tan psi = (2a (q2 - q1) + 2b (q4 - q3)) / (4a^2 + 4b^2), then solves
        z - x t = (q1 + q2)/2 and x + z t = (q3 + q4)/2. It is exact for
        consistent measurements, so the iteration usually stops after one step.
        """
        q1, q2, q3, q4 = _vector(q, 4, "q").tolist()
        if not (isinstance(tol, int | float) and tol > 0):
            raise ValueError(f"tol must be a float > 0, got {tol!r}")
        if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
            raise ValueError(f"max_iter must be an int >= 1, got {max_iter!r}")
        a, b = self._a, self._b
        if y_guess is None:
            t = (2.0 * a * (q2 - q1) + 2.0 * b * (q4 - q3)) / (4.0 * (a * a + b * b))
            m1 = 0.5 * (q1 + q2)
            m2 = 0.5 * (q3 + q4)
            x = (m2 - t * m1) / (1.0 + t * t)
            z = m1 + x * t
            psi = math.atan(t)
        else:
            x, z, psi = _vector(y_guess, 3, "y_guess").tolist()
        for _ in range(max_iter):
            t, a1, a2, a3, a4 = self._rows(x, z, psi)
            r1 = z - (a + x) * t - q1
            r2 = z + (a - x) * t - q2
            r3 = x - (b - z) * t - q3
            r4 = x + (b + z) * t - q4
            # Normal equations J^T J dy = J^T r; J^T J has the arrow pattern.
            s12, s34 = r1 + r2, r3 + r4
            d = 2.0 * (1.0 + t * t)
            dx, dz, dpsi = _solve_arrow(
                d,
                -t * (a1 + a2) + a3 + a4,
                a1 + a2 + t * (a3 + a4),
                a1 * a1 + a2 * a2 + a3 * a3 + a4 * a4,
                -t * s12 + s34,
                s12 + t * s34,
                a1 * r1 + a2 * r2 + a3 * r3 + a4 * r4,
            )
            x -= dx
            z -= dz
            psi -= dpsi
            if max(abs(dx), abs(dz), abs(dpsi)) <= tol:
                break
        # ||IK(y) - q||: the inverse kinematics inline, the norm as numpy.linalg.norm forms it.
        t = math.tan(psi)
        r = np.array([z - (a + x) * t - q1, z + (a - x) * t - q2,
                      x - (b - z) * t - q3, x + (b + z) * t - q4])
        return np.array([x, z, psi]), math.sqrt(r.dot(r))

    def consistency_residual(self, q: np.ndarray) -> float:
        """Disagreement of the two tan psi estimates, (q2 - q1)/(2a) - (q4 - q3)/(2b) [-].

        Zero for any output of :meth:`inverse_kinematics`; a calibration or
        fault indicator for measured drive positions (plant.md §9.3).

        Parameters
        ----------
        q : (4,) array_like
            Drive positions [m].
        """
        q1, q2, q3, q4 = _vector(q, 4, "q").tolist()
        return float((q2 - q1) / (2.0 * self._a) - (q4 - q3) / (2.0 * self._b))

    def in_workspace(
        self, y: np.ndarray, limits: tuple[float, float, float] = DEFAULT_WORKSPACE
    ) -> bool:
        """Whether |x| <= limits[0], |z| <= limits[1] and |psi| <= limits[2] (inclusive).

        Parameters
        ----------
        y : (3,) array_like
            Pose [m, m, rad].
        limits : (3,) array_like
            Half-widths [m, m, rad], all >= 0. Default 0.12 m, 0.12 m, 10 deg.
        """
        y = _vector(y, 3, "y")
        lim = _vector(limits, 3, "limits")
        if np.any(lim < 0):
            raise ValueError(f"limits must be >= 0, got {lim}")
        return bool(np.all(np.abs(y) <= lim))

    # ------------------------------------------------------------------ statics
    def gravity(self, y: np.ndarray) -> np.ndarray:
        """Generalized gravity force G(y) = dV/dy [N, N, N m], shape (3,).

        Notes
        -----
        G = [0, m_p g, 0] + m_c g (J1 + J2)^T: the platform's weight plus that of
        the two carriages on the vertical guides (their height is q1, q2). Rotor
        and screw inertia have no weight. Zero in the horizontal configuration.
        """
        x, z, psi = _vector(y, 3, "y").tolist()
        t, a1, a2, _, _ = self._rows(x, z, psi)
        gc = self._g_carriage
        return np.array([-2.0 * t * gc, self._g_platform + 2.0 * gc, (a1 + a2) * gc])

    def gravity_drive_forces(self, y: np.ndarray) -> np.ndarray:
        """Minimum-norm drive forces that hold the weight, F_g = J (J^T J)^-1 G [N], shape (4,).

        J^T F_g = G exactly and F_g has no null-space (internal) component
        (plant.md §3.2).
        """
        x, z, psi = _vector(y, 3, "y").tolist()
        return np.array(self._gravity_drive_forces(x, z, psi))

    def _gravity_drive_forces(
        self, x: float, z: float, psi: float
    ) -> tuple[float, float, float, float]:
        """Scalar kernel of :meth:`gravity_drive_forces` (same operations as gravity())."""
        t, a1, a2, a3, a4 = self._rows(x, z, psi)
        gc = self._g_carriage
        g0, g1, g2 = -2.0 * t * gc, self._g_platform + 2.0 * gc, (a1 + a2) * gc
        w0, w1, w2 = _solve_arrow(
            2.0 * (1.0 + t * t),
            -t * (a1 + a2) + a3 + a4,
            a1 + a2 + t * (a3 + a4),
            a1 * a1 + a2 * a2 + a3 * a3 + a4 * a4,
            g0,
            g1,
            g2,
        )
        return (
            -t * w0 + w1 + a1 * w2,
            -t * w0 + w1 + a2 * w2,
            w0 + t * w1 + a3 * w2,
            w0 + t * w1 + a4 * w2,
        )

    def null_space(self, y: np.ndarray) -> np.ndarray:
        """Unit vector n spanning the null space of J(y)^T, with n[0] > 0, shape (4,).

        Parameters
        ----------
        y : (3,) array_like
            Pose [m, m, rad] (validated; the result does not depend on it).

        Notes
        -----
        The first two columns of J^T n = 0 force n1 + n2 = 0 and n3 + n4 = 0;
        the third then gives a n1 + b n3 = 0 for every pose, so
        n = [b, -b, -a, a] / sqrt(2 (a^2 + b^2)) (∝ [1, -1, -1, 1] for a = b).
        """
        _vector(y, 3, "y")
        return self._null.copy()

    def internal_force(self, y: np.ndarray, drive_forces: np.ndarray) -> float:
        """Internal (preload) force n^T F [N]: the part of F that moves nothing.

        Parameters
        ----------
        y : (3,) array_like
            Pose [m, m, rad].
        drive_forces : (4,) array_like
            Drive forces [N].
        """
        return float(self.null_space(y) @ _vector(drive_forces, 4, "drive_forces"))

    def condition_number(self, y: np.ndarray) -> float:
        """2-norm condition number of J(y) [-] (2.02 at the home pose for a = b = 0.35 m)."""
        s = np.linalg.svd(self.jacobian(y), compute_uv=False)
        return float(s[0] / s[-1])

    def _condition_number_arrow(self, x: float, z: float, psi: float) -> float:
        """cond2(J) in closed form from the arrow pattern of J^T J (no SVD).

        J^T J = [[d, 0, e], [0, d, f], [e, f, g]] has the eigenvalue d (eigenvector
        (f, -e, 0)) and those of [[d, r], [r, g]], r = hypot(e, f), which bracket it:
        l+ = (d + g)/2 + sqrt(((d - g)/2)^2 + r^2) and l- = (d g - r^2) / l+ (the
        product form avoids cancellation). cond2(J) = sqrt(l+ / l-); equal to
        :meth:`condition_number` to rounding (tests/test_fast_path.py).
        """
        t, a1, a2, a3, a4 = self._rows(x, z, psi)
        d = 2.0 * (1.0 + t * t)
        r = math.hypot(-t * (a1 + a2) + a3 + a4, a1 + a2 + t * (a3 + a4))
        g = a1 * a1 + a2 * a2 + a3 * a3 + a4 * a4
        big = 0.5 * (d + g) + math.hypot(0.5 * (d - g), r)
        small = (d * g - r * r) / big
        return math.sqrt(big / small) if small > 0.0 else math.inf

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, y: np.ndarray) -> np.ndarray:
        """Mass matrix M(y) = M_p + m_d J^T J, shape (3, 3) [kg, kg, kg m^2].

        M_p = diag(m_p, m_p, I_p + 4 I_s); the drives' carriages, rotors and
        screws enter through the drive mass m_d (plant.md §9.4).
        """
        jac = self.jacobian(y)
        return np.diag([self._mp, self._mp, self._ir]) + self._md * (jac.T @ jac)

    def coriolis(self, y: np.ndarray, ydot: np.ndarray) -> np.ndarray:
        """Velocity-product force c(y, y') = m_d J^T h [N, N, N m], shape (3,).

        Quadratic in y', so c(y, 0) = 0.
        """
        return self._md * (self.jacobian(y).T @ self.jacobian_dot_ydot(y, ydot))

    def kinetic_energy(self, y: np.ndarray, ydot: np.ndarray) -> float:
        """Kinetic energy T = 1/2 y'^T M(y) y' [J]."""
        ydot = _vector(ydot, 3, "ydot")
        return float(0.5 * ydot @ self.mass_matrix(y) @ ydot)

    def _accelerations(
        self,
        x: float,
        z: float,
        psi: float,
        xd: float,
        zd: float,
        psid: float,
        forces: Sequence[float],
        external: Sequence[float] = (0.0, 0.0, 0.0),
        friction: Callable[[float, float, float, float], tuple[float, float, float, float]]
        | None = None,
        gravity: bool = True,
    ) -> tuple[float, float, float]:
        """Scalar kernel of y'' = M^-1 (J^T (F + F_fric(q')) + Q_ext - c - G).

        ``forces`` are the 4 drive forces [N] and ``external`` the generalized
        load [N, N, N m], both as plain float sequences. ``friction``
        (optional) maps the 4 carriage velocities [m/s] to their friction
        forces [N]; the plant passes its law here so that q' = J y' is
        computed once. ``gravity=False`` drops G (for the drift f = -M^-1 c).
        This is the plant's inner loop, so J and h are inlined (same formulas
        as :meth:`jacobian` and :meth:`jacobian_dot_ydot`).
        """
        f1, f2, f3, f4 = forces
        ex, ez, em = external
        a, b, md = self._a, self._b, self._md
        t = math.tan(psi)
        s2 = 1.0 + t * t
        a1, a2, a3, a4 = -(a + x) * s2, (a - x) * s2, -(b - z) * s2, (b + z) * s2
        if friction is not None:
            # Friction acts on the carriage velocities q' = J y'.
            base12 = zd - t * xd
            base34 = xd + t * zd
            fr1, fr2, fr3, fr4 = friction(
                base12 + a1 * psid, base12 + a2 * psid, base34 + a3 * psid, base34 + a4 * psid
            )
            f1 += fr1
            f2 += fr2
            f3 += fr3
            f4 += fr4
        # h = J'y' with a_i t 2 psid^2 = -(a + x) s2 t 2 psid^2 etc. (plant.md §9.2).
        w = 2.0 * s2 * psid
        k = 2.0 * t * psid * psid
        hx = xd * w
        hz = zd * w
        p1 = f1 - md * (a1 * k - hx)
        p2 = f2 - md * (a2 * k - hx)
        p3 = f3 - md * (a3 * k + hz)
        p4 = f4 - md * (a4 * k + hz)
        # Generalized force J^T (F - m_d h) + Q_ext - G.
        p12, p34 = p1 + p2, p3 + p4
        r0 = -t * p12 + p34 + ex
        r1 = p12 + t * p34 + ez
        r2 = a1 * p1 + a2 * p2 + a3 * p3 + a4 * p4 + em
        if gravity:
            gc = self._g_carriage
            r0 += 2.0 * t * gc
            r1 -= self._g_platform + 2.0 * gc
            r2 -= (a1 + a2) * gc
        # M = M_p + m_d J^T J has the arrow pattern (M[0, 1] = 0 for every pose).
        return _solve_arrow(
            self._mp + 2.0 * md * s2,
            md * (-t * (a1 + a2) + a3 + a4),
            md * (a1 + a2 + t * (a3 + a4)),
            self._ir + md * (a1 * a1 + a2 * a2 + a3 * a3 + a4 * a4),
            r0,
            r1,
            r2,
        )

    def _acceleration_kernel(
        self,
        external: Sequence[float] = (0.0, 0.0, 0.0),
        friction: Callable[[float, float, float, float], tuple[float, float, float, float]]
        | None = None,
    ) -> Callable[..., tuple[float, float, float]]:
        """:meth:`_accelerations` specialised for the integrator's inner loop.

        Returns ``acc(x, z, psi, xd, zd, psid, f1, f2, f3, f4) -> (xdd, zdd, psidd)`` with
        the load, the friction law and gravity bound once and the arrow solve inlined.
        The floating-point operations are those of :meth:`_accelerations` (with
        ``gravity=True``), in the same order, so the results are identical; only the
        Python call overhead (about half the cost of an RK4 stage) is gone.
        """
        ex, ez, em = (float(v) for v in external)
        a, b, md = self._a, self._b, self._md
        mp, ir = self._mp, self._ir
        gc = self._g_carriage
        g_z = self._g_platform + 2.0 * gc
        tan = math.tan

        def acc(
            x: float, z: float, psi: float, xd: float, zd: float, psid: float,
            f1: float, f2: float, f3: float, f4: float,
        ) -> tuple[float, float, float]:
            t = tan(psi)
            s2 = 1.0 + t * t
            a1, a2, a3, a4 = -(a + x) * s2, (a - x) * s2, -(b - z) * s2, (b + z) * s2
            if friction is not None:
                base12 = zd - t * xd
                base34 = xd + t * zd
                fr1, fr2, fr3, fr4 = friction(
                    base12 + a1 * psid, base12 + a2 * psid, base34 + a3 * psid, base34 + a4 * psid
                )
                f1 += fr1
                f2 += fr2
                f3 += fr3
                f4 += fr4
            w = 2.0 * s2 * psid
            k = 2.0 * t * psid * psid
            hx = xd * w
            hz = zd * w
            p1 = f1 - md * (a1 * k - hx)
            p2 = f2 - md * (a2 * k - hx)
            p3 = f3 - md * (a3 * k + hz)
            p4 = f4 - md * (a4 * k + hz)
            p12, p34 = p1 + p2, p3 + p4
            r0 = -t * p12 + p34 + ex
            r1 = p12 + t * p34 + ez
            r2 = a1 * p1 + a2 * p2 + a3 * p3 + a4 * p4 + em
            r0 += 2.0 * t * gc
            r1 -= g_z
            r2 -= (a1 + a2) * gc
            d = mp + 2.0 * md * s2
            e = md * (-t * (a1 + a2) + a3 + a4)
            f = md * (a1 + a2 + t * (a3 + a4))
            g = ir + md * (a1 * a1 + a2 * a2 + a3 * a3 + a4 * a4)
            u2 = (r2 - (e * r0 + f * r1) / d) / (g - (e * e + f * f) / d)
            return (r0 - e * u2) / d, (r1 - f * u2) / d, u2

        return acc

    def acceleration(
        self,
        y: np.ndarray,
        ydot: np.ndarray,
        drive_forces: np.ndarray,
        external: np.ndarray | None = None,
    ) -> np.ndarray:
        """Forward dynamics y'' = M^-1 (J^T F + Q_ext - c - G).

        Parameters
        ----------
        y : (3,) array_like
            Pose [m, m, rad].
        ydot : (3,) array_like
            Velocity [m/s, m/s, rad/s].
        drive_forces : (4,) array_like
            Drive forces F along the guides [N].
        external : (3,) array_like, optional
            Generalized external force on the platform [Fx N, Fz N, M_psi N m].

        Returns
        -------
        yddot : (3,) ndarray
            Acceleration [m/s^2, m/s^2, rad/s^2].
        """
        x, z, psi = _vector(y, 3, "y").tolist()
        xd, zd, psid = _vector(ydot, 3, "ydot").tolist()
        forces = _vector(drive_forces, 4, "drive_forces").tolist()
        ext = (0.0, 0.0, 0.0) if external is None else _vector(external, 3, "external").tolist()
        return np.array(self._accelerations(x, z, psi, xd, zd, psid, forces, ext))

    def drift(self, y: np.ndarray, ydot: np.ndarray) -> np.ndarray:
        """Drift of the controller form y'' = f(y, y') + g(y) u: f = -M^-1 c, shape (3,).

        Gravity is moved into the input (u = F - F_g), so f(y, 0) = 0 for every
        pose (paper eqs. (1)-(3), plant.md §3.2) [m/s^2, m/s^2, rad/s^2].
        """
        x, z, psi = _vector(y, 3, "y").tolist()
        xd, zd, psid = _vector(ydot, 3, "ydot").tolist()
        return np.array(self._accelerations(x, z, psi, xd, zd, psid, _ZERO4, gravity=False))

    def input_matrix(self, y: np.ndarray) -> np.ndarray:
        """Input matrix g(y) = M^-1 J^T of the controller form (paper eq. (1)), shape (3, 4).

        Maps drive forces [N] to accelerations [m/s^2, m/s^2, rad/s^2].
        """
        jac = self.jacobian(y)
        mass = np.diag([self._mp, self._mp, self._ir]) + self._md * (jac.T @ jac)
        return np.linalg.solve(mass, jac.T)

    # ------------------------------------------------------------------ factored fast paths
    def _pose(self, x: float, z: float, psi: float) -> tuple[float, ...]:
        """Pose-only terms of the dynamics, computed once per pose (last pose cached).

        Returns ``(t, s2, A1, A2, A3, A4, d, e, f, schur)``: t = tan psi, s2 = sec^2 psi,
        the psi column A_i of J, the arrow entries of M = M_p + m_d J^T J
        (``[[d, 0, e], [0, d, f], [e, f, g]]``) and the Schur complement
        ``g - (e^2 + f^2)/d`` of the last unknown. Every value is computed with
        the same floating-point operations as in :meth:`_accelerations`, so the
        factored paths below reproduce :meth:`drift` bit for bit.
        """
        key = (x, z, psi)
        if key == self._pose_key:
            return self._pose_val
        a, b, md = self._a, self._b, self._md
        t = math.tan(psi)
        s2 = 1.0 + t * t
        a1, a2, a3, a4 = -(a + x) * s2, (a - x) * s2, -(b - z) * s2, (b + z) * s2
        d = self._mp + 2.0 * md * s2
        e = md * (-t * (a1 + a2) + a3 + a4)
        f = md * (a1 + a2 + t * (a3 + a4))
        g = self._ir + md * (a1 * a1 + a2 * a2 + a3 * a3 + a4 * a4)
        val = (t, s2, a1, a2, a3, a4, d, e, f, g - (e * e + f * f) / d)
        self._pose_key, self._pose_val = key, val
        return val

    def _drift_rows(self, pose: tuple[float, ...], ydots: list) -> list[tuple[float, float, float]]:
        """f = -M^-1 m_d J^T h for each velocity row at one factored pose (scalar kernel).

        The operations (and their order) are those of :meth:`_accelerations` with zero
        forces, no external load, no friction and no gravity, so each row equals
        :meth:`drift` exactly.
        """
        t, s2, a1, a2, a3, a4, d, e, f, schur = pose
        md = self._md
        out = []
        for xd, zd, psid in ydots:
            w = 2.0 * s2 * psid
            k = 2.0 * t * psid * psid
            hx = xd * w
            hz = zd * w
            p1 = 0.0 - md * (a1 * k - hx)
            p2 = 0.0 - md * (a2 * k - hx)
            p3 = 0.0 - md * (a3 * k + hz)
            p4 = 0.0 - md * (a4 * k + hz)
            p12, p34 = p1 + p2, p3 + p4
            r0 = -t * p12 + p34 + 0.0
            r1 = p12 + t * p34 + 0.0
            r2 = a1 * p1 + a2 * p2 + a3 * p3 + a4 * p4 + 0.0
            u2 = (r2 - (e * r0 + f * r1) / d) / schur
            out.append(((r0 - e * u2) / d, (r1 - f * u2) / d, u2))
        return out

    def drift_batch(self, y: np.ndarray, ydot: np.ndarray) -> np.ndarray:
        """:meth:`drift` for many velocities (and optionally many poses) in one call.

        Parameters
        ----------
        y : (3,) or (k, 3) array_like
            One pose shared by every row (the difference linearization's case: only the
            velocity changes along its path) or one pose per row [m, m, rad].
        ydot : (k, 3) array_like
            Velocities [m/s, m/s, rad/s].

        Returns
        -------
        f : (k, 3) ndarray
            Row i is ``drift(y, ydot[i])`` (``drift(y[i], ydot[i])``) [m/s^2, m/s^2, rad/s^2].

        Notes
        -----
        f(y, y') = -M(y)^-1 m_d J(y)^T h(y, y'): M and J depend on the pose only, so for a
        shared pose the pose terms (tan psi, the psi column of J, the arrow factor of M) are
        computed once and each row costs one h and one back-substitution. The arithmetic is
        the same as :meth:`drift`'s, so the rows are equal to it bit for bit.
        """
        v = np.asarray(ydot, dtype=float)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"ydot must have shape (k, 3), got shape {v.shape}")
        vl = v.tolist()
        # The sum of finite velocities overflows only far beyond any physical value.
        if not math.isfinite(sum(map(sum, vl))):
            raise ValueError(f"ydot must be finite, got {v}")
        p = np.asarray(y, dtype=float)
        if p.shape == (3,):
            x, z, psi = p.tolist()
            if not (math.isfinite(x) and math.isfinite(z) and math.isfinite(psi)):
                raise ValueError(f"y must be finite, got {p}")
            rows = self._drift_rows(self._pose(x, z, psi), vl)
        elif p.shape == v.shape:
            if not np.all(np.isfinite(p)):
                raise ValueError(f"y must be finite, got {p}")
            rows = [self._drift_rows(self._pose(*pose), [vel])[0]
                    for pose, vel in zip(p.tolist(), vl, strict=True)]
        else:
            raise ValueError(f"y must have shape (3,) or {v.shape}, got shape {p.shape}")
        return np.array(rows, dtype=float).reshape(v.shape)

    def _input_matrix_rows(self, pose: tuple[float, ...]) -> list[list[float]]:
        """g = M^-1 J^T at a factored pose: one arrow back-substitution per drive."""
        t, _, a1, a2, a3, a4, d, e, f, schur = pose
        cols = []
        for r0, r1, r2 in ((-t, 1.0, a1), (-t, 1.0, a2), (1.0, t, a3), (1.0, t, a4)):
            u2 = (r2 - (e * r0 + f * r1) / d) / schur
            cols.append(((r0 - e * u2) / d, (r1 - f * u2) / d, u2))
        return [list(row) for row in zip(*cols, strict=True)]

