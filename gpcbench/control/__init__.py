"""Predictive-control numerics: linearization, model, discretization, prediction, solve; GPC, PSD, observer.

Arrays and plain parameters in, arrays out: nothing here knows about configs, files or plots.
Wrongly shaped arrays raise :class:`~gpcbench.errors.DimensionError`, other bad values a
plain ``ValueError`` (python-control style messages, ``"A: expected (6, 6), got (6, 4)"``).

The modules, in pipeline order (one GPC step runs them all, paper §2-3):

- :mod:`~gpcbench.control.linearize`: f(y, ẏ) = a1 y + a2 ẏ by telescoping differences
  (:func:`difference_decomposition`, eqs. 4-12) or the tangent model;
- :mod:`~gpcbench.control.compose`: the continuous state-space model (:func:`continuous_model`,
  eqs. 14, 18-22);
- :mod:`~gpcbench.control.discretize`: zero-order hold, truncated series or exact (eq. 15);
- :mod:`~gpcbench.control.predict`: ŷ = F X(k) + G U (:func:`prediction_matrices`, eqs. 23-24);
- :mod:`~gpcbench.control.solve`: the square-root QR solve of the criterion
  (:func:`solve_square_root`, eqs. 25-30);
- :mod:`~gpcbench.control.qp`, :mod:`~gpcbench.control.constrained`: the same criterion under
  linear inequalities (:func:`solve_constrained`, a dual active-set method on R1) and the
  drive-force limits of a GPC as such inequalities (:class:`DriveConstraints`);
- :mod:`~gpcbench.control.gpc`: :class:`GPCController`, the pipeline every sample;
- :mod:`~gpcbench.control.model`: :class:`RobotModel`, the controller's view of the robot;
- :mod:`~gpcbench.control.observer`, :mod:`~gpcbench.control.psd`: the Kalman observer of
  [y, ẏ, ÿ] and the per-drive PSD baseline.

Examples
--------
>>> import numpy as np
>>> from gpcbench.control import discretize, prediction_matrices, solve_square_root
>>> A, B = discretize([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], 0.1, method="zoh")
>>> F, G = prediction_matrices(A, B, [[1.0, 0.0]], N=5)
>>> u, cost = solve_square_root(F, G, [0.0, 0.0], np.ones(5), 1.0, 1e-3)
>>> u.shape, bool(cost < 1.0)
((5,), True)
"""

from gpcbench.control.compose import continuous_model
from gpcbench.control.constrained import DriveConstraints
from gpcbench.control.discretize import discretize
from gpcbench.control.gpc import SOLVE_STAGES, STAGES, VARIANTS, ControllerModel, GPCController, GPCSolution, GPCStep
from gpcbench.control.linearize import difference_decomposition, tangent_linearization
from gpcbench.control.model import RobotModel
from gpcbench.control.observer import KalmanObserver
from gpcbench.control.predict import prediction_matrices
from gpcbench.control.psd import PSDController
from gpcbench.control.qp import QPInfo, solve_constrained
from gpcbench.control.solve import solve_square_root

__all__ = [
    "SOLVE_STAGES",
    "STAGES",
    "VARIANTS",
    "ControllerModel",
    "DriveConstraints",
    "GPCController",
    "GPCSolution",
    "GPCStep",
    "KalmanObserver",
    "PSDController",
    "QPInfo",
    "RobotModel",
    "continuous_model",
    "difference_decomposition",
    "discretize",
    "prediction_matrices",
    "solve_constrained",
    "solve_square_root",
    "tangent_linearization",
]
