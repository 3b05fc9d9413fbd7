"""Rigid-body dynamics of the Sliding Star: M, c, G, the forward dynamics and f, g.

The reduced Lagrange equations of plant.md §9.4::

    M(y) y'' + c(y, y') + G(y) = J(y)^T F + Q_ext

with ``M = M_p + m_d J^T J`` (M_p = diag(m_p, m_p, I_p + 4 I_s), m_d the drive mass),
``c = J^T (m_d h)`` (h = J'y') and gravity ``G``. The controller form of the paper,
y'' = f(y, y') + g(y) u with f = -M^-1 c and g = M^-1 J^T (gravity moved into the
input), is evaluated by the same kernels.

One scalar kernel per term, on plain floats: the pose factor of M
(:func:`~gpcbench.robot.kinematics.pose_factor` with the mass weights), gravity
(:func:`gravity_terms`) and the equation of motion (:func:`solve_motion`). Every
public method, the plant's integrator and the controller model call these.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from gpcbench._validate import check_array
from gpcbench.robot.kinematics import (
    Array,
    Kinematics,
    PoseFactor,
    _pose,
    jacobian_times,
    jacobian_transpose_times,
    jdot_ydot,
    pose_factor,
    solve_arrow,
)
from gpcbench.robot.parameters import RobotParameters

__all__ = ["FrictionLaw", "SlidingStar", "gravity_terms", "input_columns", "solve_motion"]

#: Scalar friction law (v1, v2, v3, v4) [m/s] -> (F1, F2, F3, F4) [N] of the 4 drives.
FrictionLaw = Callable[[float, float, float, float], tuple[float, float, float, float]]

_ZERO3 = (0.0, 0.0, 0.0)
_ZERO4 = (0.0, 0.0, 0.0, 0.0)


def gravity_terms(pose: PoseFactor, weight: float, carriage: float) -> tuple[float, float, float]:
    """Generalized gravity force G(y) = dV/dy at a factored pose [N, N, N m].

    Parameters
    ----------
    pose : PoseFactor
        Any factor of the pose (only t, A1 and A2 are used).
    weight : float
        Platform weight m_p g [N].
    carriage : float
        Weight of one carriage m_c g [N].

    Notes
    -----
    G = [0, m_p g, 0] + m_c g (J1 + J2)^T: the platform's weight plus that of the two
    carriages on the vertical guides (their height is q1, q2).
    """
    t, _, a1, a2, _, _, _, _, _, _, _ = pose
    return -2.0 * t * carriage, weight + 2.0 * carriage, (a1 + a2) * carriage


def solve_motion(
    pose: PoseFactor,
    drive_mass: float,
    gravity: tuple[float, float, float],
    xd: float,
    zd: float,
    psid: float,
    f1: float,
    f2: float,
    f3: float,
    f4: float,
    ex: float,
    ez: float,
    em: float,
) -> tuple[float, float, float]:
    """Solve the equation of motion y'' = M^-1 (J^T (F - m_d h) + Q_ext - G) at a factored pose.

    Parameters
    ----------
    pose : PoseFactor
        Factor of the mass matrix M(y) (weights m_p, I_p + 4 I_s, m_d).
    drive_mass : float
        m_d [kg].
    gravity : (3,) tuple of float
        G(y) from :func:`gravity_terms`, or zeros (the drift f) [N, N, N m].
    xd, zd, psid : float
        Velocity [m/s, m/s, rad/s].
    f1, f2, f3, f4 : float
        Drive forces [N] (friction included).
    ex, ez, em : float
        External generalized load [N, N, N m].

    Returns
    -------
    tuple of 3 float
        y'' [m/s^2, m/s^2, rad/s^2].
    """
    h1, h2, h3, h4 = jdot_ydot(pose, xd, zd, psid)
    r0, r1, r2 = jacobian_transpose_times(
        pose, f1 - drive_mass * h1, f2 - drive_mass * h2, f3 - drive_mass * h3, f4 - drive_mass * h4
    )
    g0, g1, g2 = gravity
    return solve_arrow(pose, r0 + ex - g0, r1 + ez - g1, r2 + em - g2)


def input_columns(pose: PoseFactor) -> tuple[tuple[float, float, float], ...]:
    """Return the 4 columns of g = M^-1 J^T at a factored pose of M (the drive inputs' accelerations).

    Column i is one back-substitution with the arrow factor for J^T e_i = row i of J,
    (-t, 1, A1), (-t, 1, A2), (1, t, A3), (1, t, A4) (what :func:`jacobian_transpose_times`
    gives for a unit vector, bit for bit) [m/s^2 per N, rad/s^2 per N].
    """
    t, _, a1, a2, a3, a4, _, _, _, _, _ = pose
    return (solve_arrow(pose, -t, 1.0, a1), solve_arrow(pose, -t, 1.0, a2),
            solve_arrow(pose, 1.0, t, a3), solve_arrow(pose, 1.0, t, a4))


class SlidingStar(Kinematics):
    """Kinematics and dynamics of the Sliding Star in platform coordinates.

    Parameters
    ----------
    params : RobotParameters, optional
        Geometry and mass properties; the defaults are plant.md §2.3.

    Notes
    -----
    The kinematics (IK, FK, J, J'y', null space, cond(J)) are inherited from
    :class:`~gpcbench.robot.kinematics.Kinematics`; the dynamics are defined here.

    Examples
    --------
    >>> robot = SlidingStar()
    >>> np.round(np.diag(robot.mass_matrix(np.zeros(3))), 2)
    array([16.05, 16.05,  3.32])
    >>> np.round(robot.gravity_drive_forces(np.zeros(3)), 1)
    array([22.6, 22.6,  0. ,  0. ])
    """

    def __init__(self, params: RobotParameters | None = None) -> None:
        super().__init__(params)
        p = self.params
        self._mp = float(p.platform_mass)
        self._ir = float(p.platform_rotational_inertia)
        self._md = float(p.drive_mass)
        g = float(p.gravity) if p.vertical else 0.0
        self._g_platform = self._mp * g  # weight of the platform [N]
        self._g_carriage = float(p.carriage_mass) * g  # weight of one carriage [N]
        self._mass_key: tuple[float, float, float] | None = None
        self._mass_val: PoseFactor = pose_factor(self._a, self._b, self._mp, self._ir, self._md, 0.0, 0.0, 0.0)

    # ------------------------------------------------------------------ scalar API
    def mass_factor(self, x: float, z: float, psi: float) -> PoseFactor:
        """:func:`~gpcbench.robot.kinematics.pose_factor` of M(y) at a pose given as floats.

        The last pose's factor is kept: the controller model asks for it twice per sample
        (the drift's velocity path and the input matrix, at the same pose).
        """
        key = (x, z, psi)
        if key != self._mass_key:
            self._mass_key = key
            self._mass_val = pose_factor(self._a, self._b, self._mp, self._ir, self._md, x, z, psi)
        return self._mass_val

    def accelerations(
        self,
        x: float,
        z: float,
        psi: float,
        xd: float,
        zd: float,
        psid: float,
        forces: Sequence[float],
        external: Sequence[float] = _ZERO3,
        friction: FrictionLaw | None = None,
        gravity: bool = True,
    ) -> tuple[float, float, float]:
        """Scalar forward dynamics y'' = M^-1 (J^T (F + F_fric(q')) + Q_ext - c - G).

        The plant's inner loop (no validation). ``forces`` are the 4 drive forces [N]
        and ``external`` the generalized load [N, N, N m], as plain float sequences.
        ``friction`` (optional) maps the carriage velocities q' = J y' [m/s] to their
        friction forces [N]. ``gravity=False`` drops G (the drift f = -M^-1 c).
        """
        pose = pose_factor(self._a, self._b, self._mp, self._ir, self._md, x, z, psi)
        f1, f2, f3, f4 = forces
        if friction is not None:
            fr1, fr2, fr3, fr4 = friction(*jacobian_times(pose, xd, zd, psid))
            f1 += fr1
            f2 += fr2
            f3 += fr3
            f4 += fr4
        grav = gravity_terms(pose, self._g_platform, self._g_carriage) if gravity else _ZERO3
        ex, ez, em = external
        return solve_motion(pose, self._md, grav, xd, zd, psid, f1, f2, f3, f4, ex, ez, em)

    # ------------------------------------------------------------------ statics
    def gravity(self, y: Any) -> Array:
        """Generalized gravity force G(y) = dV/dy [N, N, N m], shape (3,).

        Notes
        -----
        See :func:`gravity_terms`. Rotor and screw inertia have no weight. Zero in the
        horizontal configuration.
        """
        pose = self.jacobian_factor(*_pose("y", y))
        return np.array(gravity_terms(pose, self._g_platform, self._g_carriage))

    def gravity_drive_forces(self, y: Any) -> Array:
        """Minimum-norm drive forces that hold the weight, F_g = J (J^T J)^-1 G [N], shape (4,).

        J^T F_g = G exactly and F_g has no null-space (internal) component
        (plant.md §3.2).
        """
        return np.array(self.gravity_forces_at(*_pose("y", y)))

    def gravity_forces_at(self, x: float, z: float, psi: float) -> tuple[float, float, float, float]:
        """:meth:`gravity_drive_forces` at a pose given as floats (no validation) [N]."""
        pose = self.jacobian_factor(x, z, psi)
        grav = gravity_terms(pose, self._g_platform, self._g_carriage)
        return jacobian_times(pose, *solve_arrow(pose, *grav))

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, y: Any) -> Array:
        """Mass matrix M(y) = M_p + m_d J^T J, shape (3, 3) [kg, kg, kg m^2].

        M_p = diag(m_p, m_p, I_p + 4 I_s); the drives' carriages, rotors and
        screws enter through the drive mass m_d (plant.md §9.4).
        """
        _, _, _, _, _, _, d, e, f, g, _ = self.mass_factor(*_pose("y", y))
        return np.array([[d, 0.0, e], [0.0, d, f], [e, f, g]])

    def coriolis(self, y: Any, ydot: Any) -> Array:
        """Velocity-product force c(y, y') = J^T (m_d h) [N, N, N m], shape (3,).

        Quadratic in y', so c(y, 0) = 0.
        """
        pose = self.jacobian_factor(*_pose("y", y))
        md = self._md
        h1, h2, h3, h4 = jdot_ydot(pose, *_pose("ydot", ydot))
        return np.array(jacobian_transpose_times(pose, md * h1, md * h2, md * h3, md * h4))

    def kinetic_energy(self, y: Any, ydot: Any) -> float:
        """Kinetic energy T = 1/2 y'^T M(y) y' [J]."""
        v = check_array("ydot", ydot, (3,))
        return float(0.5 * v @ self.mass_matrix(y) @ v)

    def acceleration(
        self, y: Any, ydot: Any, drive_forces: Any, external: Any | None = None
    ) -> Array:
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

        Examples
        --------
        >>> robot = SlidingStar()
        >>> y = np.zeros(3)
        >>> np.round(robot.acceleration(y, y, robot.gravity_drive_forces(y)), 12) + 0.0
        array([0., 0., 0.])
        """
        forces = check_array("drive_forces", drive_forces, (4,)).tolist()
        ext = _ZERO3 if external is None else check_array("external", external, (3,)).tolist()
        return np.array(self.accelerations(*_pose("y", y), *_pose("ydot", ydot), forces, ext))

    def drift(self, y: Any, ydot: Any) -> Array:
        """Drift of the controller form y'' = f(y, y') + g(y) u: f = -M^-1 c, shape (3,).

        Gravity is moved into the input (u = F - F_g), so f(y, 0) = 0 for every
        pose (paper eqs. (1)-(3), plant.md §3.2) [m/s^2, m/s^2, rad/s^2].
        """
        return np.array(
            self.accelerations(*_pose("y", y), *_pose("ydot", ydot), _ZERO4, gravity=False)
        )

    def drift_batch(self, y: Any, ydot: Any) -> Array:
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
        M and J depend on the pose only, so for a shared pose the pose factor is
        computed once and each row costs one h and one back-substitution. The kernels
        are those of :meth:`drift`, so the rows equal it exactly (a row at rest is zero without
        evaluating them: c is quadratic in y'; the kernels give that zero up to its sign).
        """
        v = check_array("ydot", ydot, (None, 3))
        p = np.asarray(y, dtype=float)
        md = self._md
        if p.ndim == 1:  # the controller's case: one factor, one flat list of results
            pose = self.mass_factor(*_pose("y", p))
            # c is quadratic in y', so a row at rest is zero without solving (the last point
            # of the difference linearization's path).
            flat = [a for xd, zd, psid in v.tolist()
                    for a in (solve_motion(pose, md, _ZERO3, xd, zd, psid, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                              if xd or zd or psid else _ZERO3)]
            return np.array(flat, dtype=float).reshape(v.shape)
        poses = [self.mass_factor(*row) for row in check_array("y", p, v.shape).tolist()]
        rows = [solve_motion(pose, md, _ZERO3, xd, zd, psid, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                for pose, (xd, zd, psid) in zip(poses, v.tolist(), strict=True)]
        return np.array(rows, dtype=float).reshape(v.shape)

    def input_matrix(self, y: Any) -> Array:
        """Input matrix g(y) = M^-1 J^T of the controller form (paper eq. (1)), shape (3, 4).

        Maps drive forces [N] to accelerations [m/s^2, m/s^2, rad/s^2]: column i is one
        back-substitution with the arrow factor of M for the column J^T e_i.
        """
        c1, c2, c3, c4 = input_columns(self.mass_factor(*_pose("y", y)))
        return np.array([c1[0], c2[0], c3[0], c4[0], c1[1], c2[1], c3[1], c4[1],
                         c1[2], c2[2], c3[2], c4[2]]).reshape(3, 4)
