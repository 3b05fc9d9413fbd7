"""Adapters that put GPC and PSD behind the loop's one ``step`` signature."""

from __future__ import annotations

import numpy as np

from gpcbench.control.gpc import GPCController
from gpcbench.control.model import RobotModel
from gpcbench.control.psd import PSDController
from gpcbench.preview import SampledReference
from gpcbench.robot import SlidingStar
from gpcbench.simulate import ControlAction


class GPCPolicy:
    """GPC on the platform coordinates with the reference preview w(k+1..k+N).

    Parameters
    ----------
    controller : GPCController
        Absolute or incremental GPC.
    reference : Trajectory
        Supplies ``preview(t0, dt, n)``.
    dt : float
        Sample time [s].
    """

    def __init__(self, controller: GPCController, reference, dt: float) -> None:
        self.controller = controller
        self.reference = reference
        self.dt = float(dt)
        self.horizon = int(controller.N)
        # Previews on the sample grid are looked up in blocks (gpcbench.preview).
        self._grid = SampledReference(reference, self.dt)

    def reset(self) -> None:
        """Reset the controller (the incremental integrator starts at u = 0)."""
        self.controller.reset()

    def step(self, k: int, t: float, x_hat: np.ndarray, q_meas: np.ndarray) -> ControlAction:
        """Drive forces for sample k from the estimated state x_hat (9,)."""
        preview = self._grid.preview(t, self.dt, self.horizon)
        out = self.controller.step(x_hat, preview)
        qp = out.qp
        if qp is None:
            return ControlAction(command=out.actuator, cost=float(out.cost), stage_times=out.stage_times)
        reason = None
        if qp.status != "optimal":
            constraints = self.controller.constraints
            what = constraints.describe(qp.violated) if constraints and qp.violated is not None else "?"
            reason = f"constraint infeasible ({qp.status}): {what} cannot be met (controller.constraints.soft: false)"
        return ControlAction(command=out.actuator, cost=float(out.cost), stage_times=out.stage_times,
                             active_set=int(qp.active.size), qp_iterations=qp.iterations, stop_reason=reason)


class PSDPolicy:
    """Four independent PSD loops on the drive coordinates (reference through IK).

    Parameters
    ----------
    controller : PSDController
        The four loops.
    robot : SlidingStar
        Nominal robot for the inverse kinematics of the reference.
    reference : Trajectory
        Reference pose w(t).
    model : RobotModel, optional
        Adds the model's gravity drive forces when given (feed-forward).
    """

    def __init__(
        self, controller: PSDController, robot: SlidingStar, reference, model: RobotModel | None = None
    ) -> None:
        self.controller = controller
        self.robot = robot
        self.reference = reference
        self.model = model

    def reset(self) -> None:
        """Clear the integrators and derivative filters."""
        self.controller.reset()

    def step(self, k: int, t: float, x_hat: np.ndarray, q_meas: np.ndarray) -> ControlAction:
        """Drive forces for sample k from the encoder readings q_meas (4,)."""
        pos, _, _ = self.reference.evaluate(t)
        q_ref = self.robot.inverse_kinematics(np.asarray(pos, dtype=float).reshape(3))
        # Feed-forward goes through the controller so its clamp and anti-windup see it.
        feedforward = self.model.gravity_forces(x_hat[:3]) if self.model is not None else None
        out = self.controller.step(q_ref, q_meas, feedforward=feedforward)
        return ControlAction(command=np.asarray(out.unclamped, dtype=float), cost=None, stage_times={})
