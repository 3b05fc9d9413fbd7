"""Quadratically-optimal trajectory planning (paper §3.3), around obstacles and within drive limits.

- :mod:`~gpcbench.planning.shrinking`: the shrinking-horizon planner (:func:`plan_trajectory`,
  :func:`plan_schedule`, :class:`PlanBlocked`);
- :mod:`~gpcbench.planning.constraints`: the inequality rows of one solve (:class:`PlanLimits`);
- :mod:`~gpcbench.planning.obstacles`: convex obstacles in the x–z plane (:class:`Circle`, :class:`Box`);
- :mod:`~gpcbench.planning.result`: :class:`PlanResult` and the trajectory file's drive columns.

The package takes arrays and plain parameters (no config, MCAP or matplotlib).
"""

from gpcbench.control.gpc import SOLVE_STAGES
from gpcbench.planning.constraints import PlanLimits
from gpcbench.planning.obstacles import HUB_EDGE, Box, Circle, Obstacle, clearance, segment_closest
from gpcbench.planning.result import PlanResult, drive_columns, model_order
from gpcbench.planning.shrinking import PlanBlocked, plan_schedule, plan_trajectory, robot_dynamics

__all__ = [
    "HUB_EDGE", "SOLVE_STAGES", "Box", "Circle", "Obstacle", "PlanBlocked", "PlanLimits", "PlanResult", "clearance",
    "drive_columns", "model_order", "plan_schedule", "plan_trajectory", "robot_dynamics", "segment_closest",
]
