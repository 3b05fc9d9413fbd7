"""The controller's view of the robot: f(y, y'), g(y) and the gravity feed-forward.

The paper writes the robot as y'' = f(y, y') + g(y) u (eq. 1) with gravity moved
into the input (eq. 3), so that f(y, 0) = 0 for every pose and the difference
linearization gives a1 = 0 (eq. 12). Two readings of the input are supported
(plant.md §3.2-3.3):

* ``drives``: u is the vector of 4 drive forces minus the gravity share,
  g = M^-1 J^T, and the applied forces are F = u + F_g with the minimum-norm
  gravity forces F_g = (J^T)^+ G;
* ``generalized``: u is a generalized force (3), g = M^-1, and the drive forces
  are the minimum-norm distribution F = (J^T)^+ (u + G).

This module implements the ``ControllerModel`` protocol of :mod:`gpcbench.control.gpc`.
It holds the *nominal* robot; the plant has its own.
"""

from __future__ import annotations

import math

import numpy as np

from gpcbench.robot import SlidingStar


def _pose(y: np.ndarray) -> tuple[float, float, float]:
    """(x, z, psi) as Python floats; ValueError unless y is a finite (3,) vector."""
    arr = np.asarray(y, dtype=float)
    if arr.shape != (3,):
        raise ValueError(f"y must have shape (3,), got shape {arr.shape}")
    x, z, psi = arr.tolist()
    if not (math.isfinite(x) and math.isfinite(z) and math.isfinite(psi)):
        raise ValueError(f"y must be finite, got {arr}")
    return x, z, psi


class RobotModel:
    """Controller model of the Sliding Star.

    Parameters
    ----------
    robot : SlidingStar
        The nominal robot the controller believes in.
    inputs : {"drives", "generalized"}
        GPC input space (see module docstring).
    gravity_scale : float
        Scale of the model's gravity relative to the nominal robot,
        ``1 + plant.gravity_model_error`` [-].
    gravity_feedforward : bool
        Whether :meth:`to_actuator` adds the gravity forces.
    """

    def __init__(
        self,
        robot: SlidingStar,
        inputs: str = "drives",
        gravity_scale: float = 1.0,
        gravity_feedforward: bool = True,
    ) -> None:
        if inputs not in ("drives", "generalized"):
            raise ValueError(f"inputs must be 'drives' or 'generalized', got {inputs!r}")
        self.robot = robot
        self.inputs = inputs
        self.gravity_scale = float(gravity_scale)
        self.gravity_feedforward = bool(gravity_feedforward)
        self.ny = 3
        self.nu = 4 if inputs == "drives" else 3

    def drift(self, y: np.ndarray, ydot: np.ndarray) -> np.ndarray:
        """f(y, y') = -M^-1 c [m/s^2, rad/s^2], shape (3,); zero for y' = 0."""
        return self.robot.drift(y, ydot)

    def drift_batch(self, y: np.ndarray, ydot: np.ndarray) -> np.ndarray:
        """:meth:`drift` at one pose ``y`` (3,) for the velocities ``ydot`` (k, 3) -> (k, 3).

        M(y) and J(y) are factored once for all rows and each row equals :meth:`drift`
        exactly (:meth:`gpcbench.robot.SlidingStar.drift_batch`). The GPC controller uses
        it to evaluate the whole velocity path of the difference linearization at once.
        """
        return self.robot.drift_batch(y, ydot)

    def input_matrix(self, y: np.ndarray) -> np.ndarray:
        """g(y): (3, 4) M^-1 J^T for drive inputs, (3, 3) M^-1 for generalized inputs.

        For drive inputs the four columns are back-substitutions with the arrow-pattern
        factor of M(y) (M[0, 1] = 0 for every pose), the same factor
        :meth:`drift_batch` uses; it equals ``robot.input_matrix(y)``
        (``numpy.linalg.solve``) to rounding.
        """
        if self.inputs == "drives":
            robot = self.robot
            return np.array(robot._input_matrix_rows(robot._pose(*_pose(y))))
        return np.linalg.inv(self.robot.mass_matrix(y))

    def gravity_forces(self, y: np.ndarray) -> np.ndarray:
        """Model gravity drive forces F_g = (1 + e) (J^T)^+ G(y) [N], shape (4,)."""
        return self.gravity_scale * self.robot.gravity_drive_forces(y)

    def to_actuator(self, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Drive forces [N] (4,) from the GPC input ``u`` at pose ``y`` (paper eq. 3)."""
        u = np.asarray(u, dtype=float)
        if self.inputs == "drives":
            if u.shape != (4,):
                raise ValueError(f"u must have shape (4,), got shape {u.shape}")
            if not self.gravity_feedforward:
                return u.copy()
            # u + (1 + e) F_g(y), elementwise as gravity_forces() computes it.
            scale = self.gravity_scale
            g1, g2, g3, g4 = self.robot._gravity_drive_forces(*_pose(y))
            u1, u2, u3, u4 = u.tolist()
            return np.array([u1 + scale * g1, u2 + scale * g2, u3 + scale * g3, u4 + scale * g4])
        # Minimum-norm distribution of the generalized force: F = J (J^T J)^-1 Q.
        jac = self.robot.jacobian(y)
        forces = jac @ np.linalg.solve(jac.T @ jac, u)
        if self.gravity_feedforward:
            forces = forces + self.gravity_forces(y)
        return forces
