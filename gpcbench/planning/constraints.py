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
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_real
from gpcbench.control.constrained import DriveConstraints, actuator_map
from gpcbench.control.gpc import ControllerModel
from gpcbench.errors import SimulationError
from gpcbench.planning.obstacles import Obstacle, segment_closest

__all__ = ["BOW_FACTOR", "PlanBlocked", "PlanLimits", "blocked", "check_ends", "obstacle_rows", "solve_rows",
           "walled"]

Array = NDArray[np.float64]

#: Safety factor on the bow |a| δ²/8 of the path between two samples (the acceleration is the
#: previous plan's, not the new one's).
BOW_FACTOR = 1.5
#: Extra margin [m] for the one-sample prediction error of the linearized model (1 nm).
PREDICTION_MARGIN = 1e-9
#: Drive-force limits and the force change a rate limit allows per sample are tightened by this
#: [N]: the gravity share of the executed move is linearized in this solve's predicted pose, which
#: the nonlinear motion misses by ~1e-8 m (~2e-6 N at ~200 N/m; measured on the examples).
FORCE_MARGIN = 1e-4
#: Fraction of a limit's range (2 drive_force_max; drive_force_rate_max δ) held back on every move
#: after the executed one: the final samples of a plan whose limits are active need a little
#: authority to correct the linearized prediction (without it the incremental example with both
#: limits active arrived at 3.4e-6 m/s instead of < 1e-6 m/s).
LIMIT_RESERVE = 1e-3
#: Moves whose force offset is linearized in the predicted pose (move 0 is the one executed).
LINEARIZED_MOVES = 2
#: Central-difference step of the gravity-share Jacobian [m, m, rad].
JACOBIAN_STEP = 1e-6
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
        """Return drive-force and rate rows for at least `moves` moves (a multiple of 32, shared).

        Move j's rows only involve moves 0..j, so the first `moves` moves' rows restricted to
        their columns are those of a solve with `moves` moves; one object per size class
        serves every solve of a shrinking plan (building one costs ~6 ms, the solve ~10).
        """
        fmax = np.inf if self.drive_force_max is None else self.drive_force_max - FORCE_MARGIN
        rate = None if self.drive_force_rate_max is None else max(
            self.drive_force_rate_max - FORCE_MARGIN / dt, 0.5 * self.drive_force_rate_max)
        return _drive_template(nu, -(-moves // 32) * 32, incremental, float(dt), float(fmax), rate)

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


@lru_cache(maxsize=16)
def _drive_template(nu: int, moves: int, incremental: bool, dt: float, fmax: float,
                    rate: float | None) -> DriveConstraints:
    return DriveConstraints(n_act=nu, nu=nu, control_horizon=moves, incremental=incremental, dt=dt,
                            lower=np.full(nu, -fmax), upper=np.full(nu, fmax), rate=rate)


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


class PlanBlocked(SimulationError):
    """No plan meets the limits.

    A planning solve had no feasible point, or the start or end pose violates the limits.

    Attributes
    ----------
    obstacle : int or None
        Index of the blocking obstacle (None: the workspace or the drive limits).
    kind : str
        ``"obstacle"``, ``"workspace"`` or ``"drives"``.
    step : int
        Sample of the solve that failed.
    """

    def __init__(self, message: str, *, kind: str, obstacle: int | None = None, step: int = 0) -> None:
        super().__init__(message)
        self.kind, self.obstacle, self.step = kind, obstacle, step


#: Row kinds besides the obstacle indices (k >= 0) in the constraint rows of a solve.
WORKSPACE, DRIVES = -1, -2


def solve_rows(limits: PlanLimits, model: ControllerModel, X0: Array, Gb: Array, prev: Array, bow: Array,
          sides: Array, u: Array, f_prev: Array | None, incremental: bool, dt: float
          ) -> tuple[Array, Array, NDArray[np.intp]]:
    """Return ``C U <= d`` of one solve and the kind of every row (obstacle index, WORKSPACE, DRIVES).

    X0 (r, nx) is the free response at steps 1..r, Gb (r, nx, M) the forced one, prev (r+1, ny)
    the previous plan at steps 0..r (step 0: now) and bow (r+1,) its bow allowance.
    """
    M = Gb.shape[2]
    Cs: list[Array] = [np.zeros((0, M))]
    ds: list[Array] = [np.zeros(0)]
    kinds: list[NDArray[np.intp]] = [np.zeros(0, np.intp)]
    if limits.obstacles:
        margin = limits.margin + BOW_FACTOR * np.maximum(bow[:-1], bow[1:]) + PREDICTION_MARGIN
        step, normal, bound, which = obstacle_rows(limits.obstacles, prev[:, :2], margin, sides)
        # n·p[step] >= bound  <=>  −nᵀ Γ U <= nᵀ Φ x − bound
        Cs.append(-np.einsum("qc,qcm->qm", normal, Gb[step - 1, :2]))
        ds.append(np.einsum("qc,qc->q", normal, X0[step - 1, :2]) - bound)
        kinds.append(which)
    wstep, coord, sb = limits.workspace_rows(prev, BOW_FACTOR * bow)
    if wstep.size:
        Cs.append(sb[:, :1] * Gb[wstep - 1, coord])
        ds.append(sb[:, 1] - sb[:, 0] * X0[wstep - 1, coord])
        kinds.append(np.full(wstep.size, WORKSPACE, np.intp))
    if limits.forces:
        C, d = _drive_rows(limits, model, X0, Gb, prev, u, f_prev, incremental, dt)
        Cs.append(C)
        ds.append(d)
        kinds.append(np.full(d.size, DRIVES, np.intp))
    return np.vstack(Cs), np.concatenate(ds), np.concatenate(kinds)


def _gravity_jacobian(model: ControllerModel, y: Array, nu: int) -> Array:
    """∂f0/∂y (n_act, ny) of the force offset f0(y) of :func:`actuator_map`, central differences.

    Step 1e-6 m (rad): truncation ~1e-12 times the third derivative, rounding ~eps |f0| / 1e-6
    ~ 1e-8 N/m; times the pose change it multiplies (< 1e-6 m) that is < 1e-14 N.
    """
    cols = []
    for k in range(y.size):
        e = np.zeros(y.size)
        e[k] = JACOBIAN_STEP
        hi = actuator_map(model, y + e, nu)[1]
        lo = actuator_map(model, y - e, nu)[1]
        cols.append((hi - lo) / (2.0 * JACOBIAN_STEP))
    return np.column_stack(cols)


def _drive_rows(limits: PlanLimits, model: ControllerModel, X0: Array, Gb: Array, prev: Array, u: Array,
                f_prev: Array | None, incremental: bool, dt: float) -> tuple[Array, Array]:
    """Drive-force and rate rows of every move, and the rate rows of the step into the hold.

    The force of move j is ``P u_j + f0(y_j)`` at the pose y_j where it acts: step j
    (absolute, held over [j, j+1)) or step j + 1 (incremental, u(t) reaches u_j there). f0 is
    taken at the previous plan's pose p, except for the first :data:`LINEARIZED_MOVES` moves:
    there ``f0(p) + ∂f0/∂y (y_j(U) − p)`` with y_j(U) this solve's prediction, so the force of
    the executed move is exact to second order in the change of plan and the one-step
    prediction error (absolute: move 0 acts at the current pose, exact). After the last move
    the hold commands f0(y_N) (linearized the same way): its step from the last planned force
    is a rate row too. P is taken at the current pose (drive inputs: P = I everywhere).
    """
    r, M = Gb.shape[0], Gb.shape[2]
    nu, ny = u.size, prev.shape[1]
    dc = limits.drive_rows(nu, r, incremental, dt)
    P, _ = actuator_map(model, prev[0].copy(), nu)
    poses = prev[1:] if incremental else prev[:-1]
    offsets = np.array([actuator_map(model, p.copy(), nu)[1] for p in poses])
    n = offsets.shape[1]
    # K[j]: ∂(force of move j)/∂U through its pose (zero where f0 is taken at p).
    K = np.zeros((r, n, M))
    for j in range(0 if incremental else 1, min(r, LINEARIZED_MOVES)):
        step = j if incremental else j - 1  # row of X0/Gb (steps 1..r) with the pose
        Jg = _gravity_jacobian(model, poses[j].copy(), nu)
        offsets[j] += Jg @ (X0[step, :ny] - poses[j])
        K[j] = Jg @ Gb[step, :ny]
    padded = np.zeros((dc.nc, n))
    padded[:r] = offsets
    C_all, d_all = dc.build(P, padded, u, f_prev)
    q = r * len(dc.kinds) * n
    C, d = C_all[:q, :M].copy(), d_all[:q].copy()
    rows = C.reshape(r, len(dc.kinds), n, M)
    # Later moves keep a reserve of the limits, so that a re-plan can still correct them.
    full = np.array([2.0 * (limits.drive_force_max or 0.0), (limits.drive_force_rate_max or 0.0) * dt])
    d.reshape(r, len(dc.kinds), n)[1:] -= (LIMIT_RESERVE * np.repeat(full, 2)[: len(dc.kinds)])[:, None]
    rows[:, 0] += K
    rows[:, 1] -= K
    if limits.drive_force_rate_max is None:
        return C, d
    dK = K.copy()
    dK[1:] -= K[:-1]
    rows[:, 2] += dK
    rows[:, 3] -= dK
    # Into the hold: |f0(y_N) − F_last| <= rate δ, F_last = rows[r−1, 0]·U + f_last.
    f_last = offsets[-1] + ((u if P is None else P @ u) if incremental else 0.0)
    Jn = _gravity_jacobian(model, prev[r].copy(), nu)
    hold = actuator_map(model, prev[r].copy(), nu)[1] + Jn @ (X0[r - 1, :ny] - prev[r])
    step_lin = Jn @ Gb[r - 1, :ny] - rows[r - 1, 0]
    step_const = hold - f_last
    assert dc.rate_dt is not None
    rate_dt = float(dc.rate_dt[0]) - (LIMIT_RESERVE * full[1] if r > 1 else 0.0)
    return np.vstack([C, step_lin, -step_lin]), np.concatenate([d, rate_dt - step_const, rate_dt + step_const])


def blocked(limits: PlanLimits, kind: int, i: int, dt: float) -> PlanBlocked:
    """Describe a solve without a feasible point; `kind` is the row that could not be met."""
    at = f"at t = {i * dt:.2f} s"
    if kind >= 0:
        ob = limits.obstacles[kind]
        return PlanBlocked(
            f"obstacle {kind + 1} ({ob.describe()}) blocks the plan {at}: no move keeps the "
            f"{limits.footprint * 1e3:.4g} mm footprint {limits.clearance * 1e3:.4g} mm clear of it",
            kind="obstacle", obstacle=kind, step=i)
    if kind == WORKSPACE:
        return PlanBlocked(f"the workspace blocks the plan {at}: no move stays inside it and clear of the "
                           "obstacles", kind="workspace", step=i)
    return PlanBlocked(f"the drive limits leave no feasible move {at} (drive_force_max "
                       f"{limits.drive_force_max} N, drive_force_rate_max {limits.drive_force_rate_max} N/s)",
                       kind="drives", step=i)


def walled(limits: PlanLimits, group: Sequence[int]) -> PlanBlocked:
    """Obstacles (indices `group`) that reach across the workspace between start and end."""
    names = " and ".join(f"obstacle {k + 1} ({limits.obstacles[k].describe()})" for k in group)
    verb = "reaches" if len(group) == 1 else "reach"
    return PlanBlocked(f"{names} {verb} across the workspace between the start and the end: no way round "
                       f"keeps the {limits.footprint * 1e3:.4g} mm footprint {limits.clearance * 1e3:.4g} mm "
                       "clear of it; no duration works", kind="obstacle", obstacle=int(group[0]))


def check_ends(limits: PlanLimits, y0: Array, y_end: Array) -> None:
    """Refuse a start or end pose that no plan can leave or reach (inside an inflated obstacle)."""
    for name, p in (("start", y0), ("end", y_end)):
        for k, ob in enumerate(limits.obstacles):
            gap = float(ob.distance(p[None, :2])[0]) - limits.margin
            if gap < -1e-12:
                raise PlanBlocked(
                    f"obstacle {k + 1} ({ob.describe()}) covers the {name} pose: the {limits.footprint * 1e3:.4g} mm "
                    f"footprint there comes {-gap * 1e3:.3g} mm inside the {limits.clearance * 1e3:.4g} mm "
                    "clearance; no duration works", kind="obstacle", obstacle=k)
