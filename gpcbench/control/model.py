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

This module defines the ``ControllerModel`` protocol the GPC works with, and implements it.
It holds the *nominal* robot; the plant has its own.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from gpcbench._validate import check_array, check_choice
from gpcbench.robot import SlidingStar

__all__ = ["ControllerModel", "RobotModel"]

Array = NDArray[np.float64]


@runtime_checkable
class ControllerModel(Protocol):
    """The controller's view of the robot: ÿ = f(y, ẏ) + g(y) u (paper eq. 1).

    Attributes
    ----------
    ny : int
        Number of outputs = degrees of freedom (3 for the Sliding Star).
    nu : int
        Number of GPC inputs (4 drive forces or 3 generalized forces).
    """

    ny: int
    nu: int

    def drift(self, y: Array, ydot: Array) -> Array:
        """f(y, ẏ), shape (ny,) [m/s², rad/s²], with f(y, 0) = 0 (eqs. 3, 7)."""
        ...

    def input_matrix(self, y: Array) -> Array:
        """g(y), shape (ny, nu)."""
        ...

    def to_actuator(self, u: Array, y: Array) -> Array:
        """Map the GPC input u (nu,) to the actuator command (n_act,), e.g. u + F_g(y) (eq. 3)."""
        ...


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
        check_choice("inputs", inputs, ("drives", "generalized"))
        self.robot = robot
        self.inputs = inputs
        self.gravity_scale = float(gravity_scale)
        self.gravity_feedforward = bool(gravity_feedforward)
        self.ny = 3
        self.nu = 4 if inputs == "drives" else 3

    def drift(self, y: Any, ydot: Any) -> Array:
        """f(y, y') = -M^-1 c [m/s^2, rad/s^2], shape (3,); zero for y' = 0."""
        return self.robot.drift(y, ydot)

    def drift_batch(self, y: Any, ydot: Any) -> Array:
        """:meth:`drift` at one pose ``y`` (3,) for the velocities ``ydot`` (k, 3) -> (k, 3).

        M(y) and J(y) are factored once for all rows and each row equals :meth:`drift`
        exactly (:meth:`gpcbench.robot.SlidingStar.drift_batch`). The GPC controller uses
        it to evaluate the whole velocity path of the difference linearization at once.
        """
        return self.robot.drift_batch(y, ydot)

    def input_matrix(self, y: Any) -> Array:
        """g(y): (3, 4) M^-1 J^T for drive inputs, (3, 3) M^-1 for generalized inputs.

        For drive inputs this is :meth:`gpcbench.robot.SlidingStar.input_matrix`: four
        back-substitutions with the arrow-pattern factor of M(y), the factor
        :meth:`drift_batch` uses.
        """
        if self.inputs == "drives":
            return self.robot.input_matrix(y)
        return np.asarray(np.linalg.inv(self.robot.mass_matrix(y)), dtype=np.float64)

    def gravity_forces(self, y: Any) -> Array:
        """Model gravity drive forces F_g = (1 + e) (J^T)^+ G(y) [N], shape (4,)."""
        forces: Array = self.gravity_scale * self.robot.gravity_drive_forces(y)
        return forces

    def actuator_map(self, y: Any) -> tuple[Array | None, Array]:
        """Affine map of :meth:`to_actuator`: F = P u + f0 [N]; P = None means the identity.

        Drives: P = I, f0 = (1 + e) F_g(y) (or 0 without feed-forward); generalized:
        P = J (JᵀJ)⁻¹ (4, 3). The constrained GPC writes its force limits with it.
        """
        zero = self.gravity_forces(y) if self.gravity_feedforward else np.zeros(4)
        if self.inputs == "drives":
            return None, zero
        jac = self.robot.jacobian(y)
        return np.asarray(jac @ np.linalg.inv(jac.T @ jac), dtype=np.float64), zero

    def to_actuator(self, u: Any, y: Any) -> Array:
        """Drive forces [N] (4,) from the GPC input ``u`` at pose ``y`` (paper eq. 3)."""
        if self.inputs == "drives":
            inputs = check_array("u", u, (4,), finite=False)
            if not self.gravity_feedforward:
                return inputs.copy()
            # u + (1 + e) F_g(y), on floats (the same products and sums as the arrays).
            s = self.gravity_scale
            x, z, psi = check_array("y", y, (3,)).tolist()
            g1, g2, g3, g4 = self.robot.gravity_forces_at(x, z, psi)
            u1, u2, u3, u4 = inputs.tolist()
            return np.array([u1 + s * g1, u2 + s * g2, u3 + s * g3, u4 + s * g4])
        # Minimum-norm distribution of the generalized force: F = J (J^T J)^-1 Q.
        generalized = check_array("u", u, (3,), finite=False)
        jac = self.robot.jacobian(y)
        forces = jac @ np.linalg.solve(jac.T @ jac, generalized)
        if self.gravity_feedforward:
            forces = forces + self.gravity_forces(y)
        return forces
