"""Reference trajectories w(t) = [x, z, ψ] for the Sliding Star, and planned-trajectory files.

- :mod:`~gpcbench.trajectory.base`: the :class:`Trajectory` base class (evaluate, preview, sample,
  bounds; start and end held at rest);
- :mod:`~gpcbench.trajectory.analytic`: :class:`SCurve`, :class:`Line`, :class:`Point`, :class:`Circle`;
- :mod:`~gpcbench.trajectory.file`: :class:`FileTrajectory` and the CSV the planner writes
  (:func:`write_trajectory_csv`).

Units: positions [m], angle ψ [rad], time [s]; derivatives accordingly.
"""

from gpcbench.trajectory.analytic import Circle, Line, Point, SCurve
from gpcbench.trajectory.base import Trajectory
from gpcbench.trajectory.file import CSV_COLUMNS, FileTrajectory, write_trajectory_csv

__all__ = [
    "CSV_COLUMNS",
    "Circle",
    "FileTrajectory",
    "Line",
    "Point",
    "SCurve",
    "Trajectory",
    "write_trajectory_csv",
]
