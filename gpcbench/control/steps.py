"""Results of one GPC step and of one window solve (:mod:`~gpcbench.control.gpc`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gpcbench.control.qp import QPInfo

__all__ = ["GPCSolution", "GPCStep"]

Array = NDArray[np.float64]


@dataclass
class GPCStep:
    """Result of one :meth:`GPCController.step`.

    Attributes
    ----------
    actuator : (n_act,) ndarray
        Command to the drives, ``model.to_actuator(u, y)`` [N].
    u : (nu,) ndarray
        GPC input applied this sample (absolute value; for the incremental
        variant the integrated ``u(k-1) + dt·ũ(k)``).
    du : (nu,) ndarray or None
        Increment rate ũ(k) = u̇ [N/s] for the incremental variant, else None.
    cost : float
        Criterion (17) at the optimum (input term on ũ for the incremental variant).
    stage_times : dict of str to float
        Seconds spent in each of :data:`~gpcbench.control.gpc.SOLVE_STAGES`.
    predicted : (N-No, ny) ndarray
        Predicted outputs ŷ(k+No+1), ..., ŷ(k+N) under the optimal sequence [m, rad].
    qp : QPInfo or None
        Active set, iterations and status of the constrained solve (None without constraints).
    """

    actuator: Array
    u: Array
    du: Array | None
    cost: float
    stage_times: dict[str, float]
    predicted: Array
    qp: QPInfo | None = None


@dataclass
class GPCSolution:
    """Result of one :meth:`GPCController.solve`: the whole optimal sequence of a window.

    Attributes
    ----------
    sequence : (Nu, nu) ndarray
        Optimal inputs u(k), ..., u(k+Nu-1) [N] (the rates ũ [N/s] for the incremental
        variant); Nu is the window's N when a window is given.
    cost : float
        Criterion at the optimum.
    stage_times : dict of str to float
        Seconds spent in each of :data:`~gpcbench.control.gpc.SOLVE_STAGES`.
    predicted : (last-No, ny) ndarray
        Predicted outputs ŷ(k+No+1), ..., ŷ(k+last) under `sequence` [m, rad].
    """

    sequence: Array
    cost: float
    stage_times: dict[str, float]
    predicted: Array


def _stage_times(t: tuple[float, float, float, float, float, float]) -> dict[str, float]:
    """Convert the clock readings of :meth:`GPCController._run` to seconds per stage."""
    return {
        "composition": t[2] - t[1],
        "linearization": t[1] - t[0],
        "discretization": t[3] - t[2],
        "prediction": t[4] - t[3],
        "solve": t[5] - t[4],
    }
