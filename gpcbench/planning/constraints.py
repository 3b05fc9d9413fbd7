"""Inequality rows of one planning solve: obstacles, workspace and drive limits (``C U <= d``).

Every solve of the shrinking-horizon planner (:mod:`gpcbench.planning.shrinking`) predicts the
whole remaining motion, X = Φ x + Γ U, and constrains it with rows built here:

- **obstacles**, as half-planes linearized about the previous plan (sequential convex
  programming): for the segment [p_a, p_a+1] of the previous plan and each obstacle, the
  outward normal n at the obstacle point nearest to that segment, and the rows
  ``n·p_a >= h(n) + m`` and ``n·p_a+1 >= h(n) + m`` of the new plan (h the obstacle's support
  function, :mod:`~gpcbench.planning.obstacles`). Every such half-plane keeps the footprint
  m away from the whole obstacle, and both ends in it keep the straight segment in it. The
  margin m is footprint + clearance + the bow of the curved path between samples,
  |a| δ²/8 (a the previous plan's acceleration there, taken 1.5×);
- **workspace**: |x|, |z|, |ψ| of the pose within the workspace half-widths;
- **drive forces and rates**: :class:`~gpcbench.control.constrained.DriveConstraints` with the
  gravity share of every move taken at the previous plan's pose.

The module takes arrays and plain parameters (no config, I/O or plotting).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_real
from gpcbench.control.constrained import DriveConstraints
from gpcbench.planning.obstacles import Obstacle, segment_closest

__all__ = ["BOW_FACTOR", "PlanLimits", "obstacle_rows"]

Array = NDArray[np.float64]

#: Safety factor on the bow |a| δ²/8 of the path between two samples (the acceleration is the
#: previous plan's, not the new one's).
BOW_FACTOR = 1.5
#: Extra margin [m] for the one-sample prediction error of the linearized model (1 nm).
PREDICTION_MARGIN = 1e-9
#: Drive-force limits are tightened by this [N]: the gravity share of a later move is taken at
#: the previous plan's pose, a sub-micrometre prediction away from where the move happens.
FORCE_MARGIN = 1e-4
#: Rows of workspace coordinates are written only where the previous plan uses more than this
#: fraction of the half-width (the others cannot become active in one re-plan).
WORKSPACE_ACTIVE = 0.5


@dataclass(frozen=True)
class PlanLimits:
    """What a plan must respect besides reaching the end.

    Parameters
    ----------
    obstacles : sequence of Obstacle, optional
        Convex obstacles in the x–z plane (:class:`~gpcbench.planning.obstacles.Circle`,
        :class:`~gpcbench.planning.obstacles.Box`).
    clearance : float >= 0, optional
        Minimum distance between the footprint and every obstacle [m].
    footprint : float >= 0, optional
        Radius of the platform's footprint circle around its centre [m].
    workspace : (3,) array_like or None, optional
        Half-widths [m, m, rad] the pose must stay within (None: no rows).
    drive_force_max : float > 0 or None, optional
        |F_i| limit of the planned drive forces [N].
    drive_force_rate_max : float > 0 or None, optional
        |dF_i/dt| limit between samples [N/s].

    Examples
    --------
    >>> from gpcbench.planning.obstacles import Circle
    >>> PlanLimits([Circle((0.0, 0.0), 0.02)], clearance=0.005).active
    True
    """

    obstacles: Sequence[Obstacle] = ()
    clearance: float = 0.0
    footprint: float = 0.0
    workspace: ArrayLike | None = None
    drive_force_max: float | None = None
    drive_force_rate_max: float | None = None
    _ws: Array | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        object.__setattr__(self, "clearance", check_real("clearance", self.clearance, lo=0.0, unit="m"))
        object.__setattr__(self, "footprint", check_real("footprint", self.footprint, lo=0.0, unit="m"))
        if self.workspace is not None:
            ws = check_array("workspace", self.workspace, (3,))
            if not (ws > 0).all():
                raise ValueError(f"workspace: expected half-widths > 0, got {ws.tolist()}")
            object.__setattr__(self, "_ws", ws.copy())
        for name in ("drive_force_max", "drive_force_rate_max"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, check_real(name, value, lo=0.0, lo_open=True))

    @property
    def active(self) -> bool:
        """Whether the plan has any inequality rows."""
        return bool(self.obstacles) or self._ws is not None or self.forces

    @property
    def forces(self) -> bool:
        """Whether drive-force or rate rows are written."""
        return self.drive_force_max is not None or self.drive_force_rate_max is not None

    @property
    def margin(self) -> float:
        """Footprint + clearance [m]."""
        return float(self.footprint + self.clearance)

    def drive_rows(self, nu: int, moves: int, incremental: bool, dt: float) -> DriveConstraints:
        """Return the drive-force and rate rows of a solve with `moves` moves."""
        fmax = np.inf if self.drive_force_max is None else self.drive_force_max - FORCE_MARGIN
        return DriveConstraints(n_act=nu, nu=nu, control_horizon=moves, incremental=incremental, dt=dt,
                                lower=np.full(nu, -fmax), upper=np.full(nu, fmax),
                                rate=self.drive_force_rate_max)

    def workspace_rows(self, prev: Array, bow: Array) -> tuple[NDArray[np.intp], NDArray[np.intp], Array]:
        """Workspace rows on the poses of steps 1..r.

        Parameters
        ----------
        prev : (r+1, 3) ndarray
            Previous plan at steps 0..r [m, m, rad].
        bow : (r+1,) ndarray
            Bow allowance at each step [m].

        Returns
        -------
        step, coord : (q,) ndarray of int
            Step (1..r) and coordinate (0 x, 1 z, 2 ψ) of each row.
        sign_bound : (q, 2) ndarray
            Rows ``sign · pose[step, coord] <= bound``.
        """
        if self._ws is None:
            z = np.zeros(0, dtype=np.intp)
            return z, z, np.zeros((0, 2))
        s, c = np.nonzero(np.abs(prev[1:]) > WORKSPACE_ACTIVE * self._ws)
        sign = np.sign(prev[1:][s, c])
        sign[sign == 0] = 1.0
        bound = self._ws[c] - np.where(c < 2, bow[s + 1], 0.0) - PREDICTION_MARGIN
        return s + 1, c, np.column_stack([sign, bound])


def obstacle_rows(obstacles: Sequence[Obstacle], prev: Array, margin: Array,
                  sides: Array) -> tuple[NDArray[np.intp], Array, Array, NDArray[np.intp]]:
    """Separating half-planes of every segment of the previous plan from every obstacle.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        The obstacles.
    prev : (r+1, 2) ndarray
        Previous plan's x, z at steps 0..r [m] (step 0: the current pose).
    margin : (r,) ndarray
        Required distance of segment s = [step s, s+1] from each obstacle [m].
    sides : (n_obstacles, 2) ndarray
        Unit normal used where the previous segment enters the obstacle (the detour side).

    Returns
    -------
    step : (q,) ndarray of int
        Prediction step (1..r) of each row.
    normal : (q, 2) ndarray
        n of the row ``n·p[step] >= bound``.
    bound : (q,) ndarray
        h(n) + margin [m].
    obstacle : (q,) ndarray of int
        The obstacle of each row.
    """
    r = prev.shape[0] - 1
    steps, normals, bounds, which = [], [], [], []
    for k, ob in enumerate(obstacles):
        # Any normal gives a safe half-plane; the search only has to find a good one.
        point, dist = segment_closest(ob, prev[:-1], prev[1:], iterations=16, grid=9)
        away = point - ob.project(point)
        length = np.hypot(away[:, 0], away[:, 1])
        inside = dist <= 1e-9
        n = np.where(inside[:, None], sides[k], away / np.maximum(length, 1e-300)[:, None])
        h = ob.support(n) + margin
        seg = np.arange(r)
        for end in (0, 1):  # the segment's start (if not the fixed current pose) and its end
            s = seg + end
            keep = s >= 1
            steps.append(s[keep])
            normals.append(n[keep])
            bounds.append(h[keep])
            which.append(np.full(int(keep.sum()), k))
    if not steps:
        return np.zeros(0, np.intp), np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.intp)
    return (np.concatenate(steps).astype(np.intp), np.concatenate(normals), np.concatenate(bounds),
            np.concatenate(which).astype(np.intp))
