"""Kinematics of the Sliding Star: IK, FK, the Jacobian, J'y', null space and cond(J).

The platform pose is ``y = [x, z, psi]`` (centre position [m], z up, and rotation
about the plane normal [rad]); the drive coordinates ``q`` (4,) are the carriage
positions along their guides [m]: drives 1 and 2 on the vertical guides x = -a and
x = +a (moving in z), drives 3 and 4 on the horizontal guides z = +b and z = -b
(moving in x). With t = tan psi and s2 = sec^2 psi = 1 + t^2 (plant.md §9.2)::

    q1 = z - (a + x) t      q2 = z + (a - x) t
    q3 = x - (b - z) t      q4 = x + (b + z) t

    J = dq/dy = [[-t, 1, A1], [-t, 1, A2], [1, t, A3], [1, t, A4]]
    A1 = -(a + x) s2,  A2 = (a - x) s2,  A3 = -(b - z) s2,  A4 = (b + z) s2

Every formula is written once, as a scalar kernel on plain floats (the arrays are
so small that numpy's per-call overhead would dominate the plant simulation):
:func:`pose_factor` (the pose terms of J and the arrow factor of
``diag(m, m, i) + w J^T J``), :func:`drive_positions`, :func:`jacobian_times`,
:func:`jacobian_transpose_times`, :func:`jdot_ydot`, :func:`solve_arrow` and
:func:`arrow_condition`. :class:`Kinematics` wraps them for arrays; the dynamics
(:mod:`gpcbench.robot.dynamics`) are built from the same kernels.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gpcbench._validate import check_array, check_int, check_real
from gpcbench.robot.parameters import DEFAULT_WORKSPACE, RobotParameters

__all__ = [
    "Kinematics",
    "PoseFactor",
    "arrow_condition",
    "drive_positions",
    "jacobian_times",
    "jacobian_transpose_times",
    "jdot_ydot",
    "pose_factor",
    "solve_arrow",
]

Array = NDArray[np.float64]

#: ``(t, s2, A1, A2, A3, A4, d, e, f, g, schur)``: t = tan psi, s2 = sec^2 psi, the psi
#: column A_i of J, the entries of the arrow matrix ``[[d, 0, e], [0, d, f], [e, f, g]]``
#: and its Schur complement ``g - (e^2 + f^2)/d`` (see :func:`pose_factor`).
PoseFactor = tuple[float, float, float, float, float, float, float, float, float, float, float]

_tan = math.tan
#: Defaults of :meth:`Kinematics.forward_kinematics`: step tolerance [m or rad], iteration cap.
_FK_TOL, _FK_MAX_ITER = 1e-13, 30


def pose_factor(
    a: float, b: float, m: float, i: float, w: float, x: float, z: float, psi: float
) -> PoseFactor:
    """Pose terms of J and the arrow factor of ``diag(m, m, i) + w J^T J``.

    Parameters
    ----------
    a, b : float
        Guide half-distances [m].
    m, i, w : float
        Weights: ``m = i = 0, w = 1`` gives J^T J (forward kinematics, cond(J));
        ``m = m_p, i = I_p + 4 I_s, w = m_d`` the mass matrix M(y).
    x, z, psi : float
        Pose [m, m, rad].

    Returns
    -------
    PoseFactor
        ``(t, s2, A1, A2, A3, A4, d, e, f, g, schur)``.

    Notes
    -----
    J^T J = [[2 s2, 0, -t (A1 + A2) + A3 + A4], [0, 2 s2, A1 + A2 + t (A3 + A4)],
    [., ., sum A_i^2]]: its (0, 1) entry is identically zero, so every matrix of the
    form ``diag(m, m, i) + w J^T J`` is an arrow matrix, solved by one Schur
    complement on the last unknown (:func:`solve_arrow`).

    Examples
    --------
    >>> f = pose_factor(0.35, 0.35, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    >>> [round(v, 4) for v in f]
    [0.0, 1.0, -0.35, 0.35, -0.35, 0.35, 2.0, 0.0, 0.0, 0.49, 0.49]
    """
    t = _tan(psi)
    s2 = 1.0 + t * t
    a1, a2, a3, a4 = -(a + x) * s2, (a - x) * s2, -(b - z) * s2, (b + z) * s2
    d = m + w * (2.0 * s2)
    e = w * (-t * (a1 + a2) + a3 + a4)
    f = w * (a1 + a2 + t * (a3 + a4))
    g = i + w * (a1 * a1 + a2 * a2 + a3 * a3 + a4 * a4)
    return t, s2, a1, a2, a3, a4, d, e, f, g, g - (e * e + f * f) / d


def drive_positions(
    a: float, b: float, t: float, x: float, z: float
) -> tuple[float, float, float, float]:
    """Inverse kinematics q(y) for t = tan psi (see the module docstring) [m]."""
    return z - (a + x) * t, z + (a - x) * t, x - (b - z) * t, x + (b + z) * t


def jacobian_times(
    pose: PoseFactor, w0: float, w1: float, w2: float
) -> tuple[float, float, float, float]:
    """J w at a factored pose: carriage velocities q' = J y' for w = y', drive forces, ..."""
    t, _, a1, a2, a3, a4, _, _, _, _, _ = pose
    b12 = -t * w0 + w1
    b34 = w0 + t * w1
    return b12 + a1 * w2, b12 + a2 * w2, b34 + a3 * w2, b34 + a4 * w2


def jacobian_transpose_times(
    pose: PoseFactor, p1: float, p2: float, p3: float, p4: float
) -> tuple[float, float, float]:
    """J^T p at a factored pose: the generalized force of drive forces p [N, N, N m]."""
    t, _, a1, a2, a3, a4, _, _, _, _, _ = pose
    p12, p34 = p1 + p2, p3 + p4
    return -t * p12 + p34, p12 + t * p34, a1 * p1 + a2 * p2 + a3 * p3 + a4 * p4


def jdot_ydot(
    pose: PoseFactor, xd: float, zd: float, psid: float
) -> tuple[float, float, float, float]:
    """Velocity-product term h = J'(y, y') y' at a factored pose [m/s^2].

    Notes
    -----
    With w = 2 s2 psi' and k = 2 t psi'^2 (plant.md §9.2)::

        h1 = A1 k - x' w    h2 = A2 k - x' w    h3 = A3 k + z' w    h4 = A4 k + z' w
    """
    t, s2, a1, a2, a3, a4, _, _, _, _, _ = pose
    w = 2.0 * s2 * psid
    k = 2.0 * t * psid * psid
    hx = xd * w
    hz = zd * w
    return a1 * k - hx, a2 * k - hx, a3 * k + hz, a4 * k + hz


def solve_arrow(pose: PoseFactor, r0: float, r1: float, r2: float) -> tuple[float, float, float]:
    """Solve ``[[d, 0, e], [0, d, f], [e, f, g]] u = r`` with the factor's Schur complement."""
    _, _, _, _, _, _, d, e, f, _, schur = pose
    u2 = (r2 - (e * r0 + f * r1) / d) / schur
    return (r0 - e * u2) / d, (r1 - f * u2) / d, u2


def arrow_condition(pose: PoseFactor) -> float:
    """cond2(J) = sqrt(l+ / l-) from the J^T J factor (``m = i = 0, w = 1``) [-].

    Notes
    -----
    J^T J = [[d, 0, e], [0, d, f], [e, f, g]] has the eigenvalue d (eigenvector
    (f, -e, 0)) and those of [[d, r], [r, g]], r = hypot(e, f), which bracket it:
    l+ = (d + g)/2 + sqrt(((d - g)/2)^2 + r^2) and l- = (d g - r^2) / l+ (the
    product form avoids cancellation). Infinite at a singular pose.
    """
    _, _, _, _, _, _, d, e, f, g, _ = pose
    r = math.hypot(e, f)
    big = 0.5 * (d + g) + math.hypot(0.5 * (d - g), r)
    small = (d * g - r * r) / big
    return math.sqrt(big / small) if small > 0.0 else math.inf


def _pose(name: str, value: Any) -> tuple[float, float, float]:
    """Check a finite (3,) pose (or velocity) and return it as three floats."""
    x, z, psi = check_array(name, value, (3,)).tolist()
    return x, z, psi


class Kinematics:
    """Kinematics of the Sliding Star in platform coordinates (base of ``SlidingStar``).

    Parameters
    ----------
    params : RobotParameters, optional
        Geometry (and mass properties, used by the dynamics); default plant.md §2.3.

    Examples
    --------
    >>> kin = Kinematics()
    >>> kin.inverse_kinematics([0.01, 0.02, 0.0])
    array([0.02, 0.02, 0.01, 0.01])
    >>> round(kin.condition_number(np.zeros(3)), 2)
    2.02
    """

    def __init__(self, params: RobotParameters | None = None) -> None:
        if params is None:
            params = RobotParameters()
        if not isinstance(params, RobotParameters):
            raise ValueError(f"params must be a RobotParameters, got {type(params).__name__}")
        self.params = params
        # Plain floats for the scalar kernels (dataclass attribute lookups are slower).
        self._a = float(params.a)
        self._b = float(params.b)
        # Null space of J^T is the same for every pose (see null_space).
        n = np.array([self._b, -self._b, -self._a, self._a])
        self._null: Array = n / np.linalg.norm(n)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params!r})"

    def jacobian_factor(self, x: float, z: float, psi: float) -> PoseFactor:
        """:func:`pose_factor` of J^T J at a pose given as floats (no validation)."""
        return pose_factor(self._a, self._b, 0.0, 0.0, 1.0, x, z, psi)

    def inverse_kinematics(self, y: Any) -> Array:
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
        x, z, psi = _pose("y", y)
        return np.array(drive_positions(self._a, self._b, _tan(psi), x, z))

    def jacobian(self, y: Any) -> Array:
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
        t, _, a1, a2, a3, a4, _, _, _, _, _ = self.jacobian_factor(*_pose("y", y))
        return np.array([[-t, 1.0, a1], [-t, 1.0, a2], [1.0, t, a3], [1.0, t, a4]])

    def jacobian_dot_ydot(self, y: Any, ydot: Any) -> Array:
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
            q'' = J y'' + h [m/s^2] (formula: :func:`jdot_ydot`).
        """
        pose = self.jacobian_factor(*_pose("y", y))
        return np.array(jdot_ydot(pose, *_pose("ydot", ydot)))

    def drive_velocity(self, y: Any, ydot: Any) -> Array:
        """Carriage velocities q' = J(y) y' [m/s], shape (4,)."""
        pose = self.jacobian_factor(*_pose("y", y))
        return np.array(jacobian_times(pose, *_pose("ydot", ydot)))

    def forward_kinematics(
        self,
        q: Any,
        y_guess: Any | None = None,
        tol: float = _FK_TOL,
        max_iter: int = _FK_MAX_ITER,
    ) -> tuple[Array, float]:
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

        Examples
        --------
        >>> kin = Kinematics()
        >>> y, res = kin.forward_kinematics(kin.inverse_kinematics([0.01, -0.02, 0.05]))
        >>> np.round(y, 12).tolist(), res < 1e-15
        ([0.01, -0.02, 0.05], True)
        """
        q1, q2, q3, q4 = check_array("q", q, (4,)).tolist()
        # The defaults (every sample of the loop) need no check.
        if not (type(tol) is float and tol == _FK_TOL and type(max_iter) is int and max_iter == _FK_MAX_ITER):
            check_real("tol", tol, lo=0.0, lo_open=True)
            check_int("max_iter", max_iter, 1)
        a, b = self._a, self._b
        if y_guess is None:
            t = (2.0 * a * (q2 - q1) + 2.0 * b * (q4 - q3)) / (4.0 * (a * a + b * b))
            m1 = 0.5 * (q1 + q2)
            m2 = 0.5 * (q3 + q4)
            x = (m2 - t * m1) / (1.0 + t * t)
            z = m1 + x * t
            psi = math.atan(t)
        else:
            x, z, psi = _pose("y_guess", y_guess)
        for _ in range(max_iter):
            pose = self.jacobian_factor(x, z, psi)
            p1, p2, p3, p4 = drive_positions(a, b, pose[0], x, z)
            # Normal equations J^T J dy = J^T r with r = IK(y) - q.
            dx, dz, dpsi = solve_arrow(
                pose, *jacobian_transpose_times(pose, p1 - q1, p2 - q2, p3 - q3, p4 - q4)
            )
            x -= dx
            z -= dz
            psi -= dpsi
            if max(abs(dx), abs(dz), abs(dpsi)) <= tol:
                break
        # ||IK(y) - q||, the norm as numpy.linalg.norm forms it.
        p1, p2, p3, p4 = drive_positions(a, b, _tan(psi), x, z)
        r = np.array([p1 - q1, p2 - q2, p3 - q3, p4 - q4])
        return np.array([x, z, psi]), math.sqrt(r.dot(r))

    def consistency_residual(self, q: Any) -> float:
        """Disagreement of the two tan psi estimates, (q2 - q1)/(2a) - (q4 - q3)/(2b) [-].

        Zero for any output of :meth:`inverse_kinematics`; a calibration or
        fault indicator for measured drive positions (plant.md §9.3).

        Parameters
        ----------
        q : (4,) array_like
            Drive positions [m].
        """
        q1, q2, q3, q4 = check_array("q", q, (4,)).tolist()
        return float((q2 - q1) / (2.0 * self._a) - (q4 - q3) / (2.0 * self._b))

    def in_workspace(self, y: Any, limits: Any = DEFAULT_WORKSPACE) -> bool:
        """Whether |x| <= limits[0], |z| <= limits[1] and |psi| <= limits[2] (inclusive).

        Parameters
        ----------
        y : (3,) array_like
            Pose [m, m, rad].
        limits : (3,) array_like
            Half-widths [m, m, rad], all >= 0. Default 0.12 m, 0.12 m, 10 deg.
        """
        pose = check_array("y", y, (3,))
        lim = check_array("limits", limits, (3,))
        if np.any(lim < 0):
            raise ValueError(f"limits must be >= 0, got {lim}")
        return bool(np.all(np.abs(pose) <= lim))

    def null_space(self, y: Any) -> Array:
        """Return the unit vector n spanning the null space of J(y)^T, with n[0] > 0, shape (4,).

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
        check_array("y", y, (3,))
        return self._null.copy()

    def internal_force(self, y: Any, drive_forces: Any) -> float:
        """Return the internal (preload) force n^T F [N]: the part of F that moves nothing.

        Parameters
        ----------
        y : (3,) array_like
            Pose [m, m, rad].
        drive_forces : (4,) array_like
            Drive forces [N].
        """
        return float(self.null_space(y) @ check_array("drive_forces", drive_forces, (4,)))

    def condition_number(self, y: Any) -> float:
        """2-norm condition number of J(y) [-] (2.02 at the home pose for a = b = 0.35 m).

        In closed form from the arrow pattern of J^T J (:func:`arrow_condition`): equal
        to the ratio of J's extreme singular values to rounding, about 10x cheaper than
        an SVD.
        """
        return arrow_condition(self.jacobian_factor(*_pose("y", y)))
