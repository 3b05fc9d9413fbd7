"""Inequality rows of one planning solve: obstacles, workspace and drive limits (``C U <= d``).

Every solve of the shrinking-horizon planner (:mod:`gpcbench.planning.shrinking`) predicts the
whole remaining motion x(1..r) and constrains it with rows built here, on the predicted poses
(state rows ``c · x(step) <= bound``, which :mod:`~gpcbench.planning.window` turns into rows
over U only where the optimum needs them) or on the moves U:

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
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_real
from gpcbench.control.constrained import DriveConstraints, actuator_map
from gpcbench.control.gpc import ControllerModel
from gpcbench.errors import SimulationError
from gpcbench.planning.obstacles import Obstacle, segment_closest

if TYPE_CHECKING:
    from gpcbench.planning.window import PlanWindow

__all__ = ["BOW_FACTOR", "PlanBlocked", "PlanLimits", "PlanRows", "blocked", "check_ends", "drive_row_bytes",
           "obstacle_rows", "solve_rows", "walled"]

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
#: The drive rows are built for a multiple of this many moves and shared by the solves of that size.
DRIVE_SIZE_CLASS = 32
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
        nc = -(-moves // DRIVE_SIZE_CLASS) * DRIVE_SIZE_CLASS
        return _drive_template(nu, nc, incremental, float(dt), float(fmax), rate)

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


def drive_row_bytes(moves: int, rate: bool, nu: int = 4) -> int:
    """Memory [bytes] of the drive-limit rows of a plan of `moves` moves with `nu` drives.

    The shared :class:`~gpcbench.control.constrained.DriveConstraints` of the largest size class
    nc (`moves` rounded up to :data:`DRIVE_SIZE_CLASS`) holds the move-to-force map S (nc·nu x
    nc·nu), its rows B (kinds/2 times S) and the one-sided rows C (kinds times S; kinds 2, or 4
    with a rate limit); a solve of r <= `moves` moves copies its kinds·nu·r x nu·r rows.

    Examples
    --------
    >>> drive_row_bytes(32, False) == (1 + 1 + 2) * 16 * 32**2 * 8 + 2 * 16 * 32**2 * 8
    True
    """
    kinds = 4 if rate else 2
    nc = -(-moves // DRIVE_SIZE_CLASS) * DRIVE_SIZE_CLASS
    return ((1 + kinds // 2 + kinds) * nc * nc + kinds * moves * moves) * nu * nu * 8


#: One shrinking plan visits the size classes in decreasing order, so one cached template serves
#: it; keeping more would hold O(N²) rows per class (:func:`drive_row_bytes` counts one).
@lru_cache(maxsize=1)
def _drive_template(nu: int, moves: int, incremental: bool, dt: float, fmax: float,
                    rate: float | None) -> DriveConstraints:
    """Build the drive rows of `moves` moves (:meth:`PlanLimits.drive_rows`)."""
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


class PlanRows(NamedTuple):
    """The rows of one solve: state rows ``coef · x(step) <= bound`` and input rows ``C U <= d``.

    ``kinds`` holds the kind of every row (obstacle index, WORKSPACE, DRIVES), the state rows
    first; :class:`~gpcbench.planning.window.PlanWindow` takes both forms. The last `tail`
    input rows belong to no move (the rate rows into the hold; :func:`~gpcbench.planning.window.row_keys`).
    """

    step: NDArray[np.intp]
    coef: Array
    bound: Array
    C: Array
    d: Array
    kinds: NDArray[np.intp]
    tail: int = 0


def solve_rows(limits: PlanLimits, model: ControllerModel, window: PlanWindow, prev: Array, bow: Array,
               sides: Array, u: Array, f_prev: Array | None, incremental: bool, dt: float) -> PlanRows:
    """Return the rows of one solve of the r moves of `window` (:class:`PlanRows`).

    prev (r+1, ny) is the previous plan at steps 0..r (step 0: now) and bow (r+1,) its bow
    allowance; obstacle and workspace rows act on the pose x(step)[:ny], drive rows on U (the
    few predicted poses they need come from ``window.response``).
    """
    r, nx = prev.shape[0] - 1, window.nx
    steps: list[NDArray[np.intp]] = [np.zeros(0, np.intp)]
    coefs: list[Array] = [np.zeros((0, nx))]
    bounds: list[Array] = [np.zeros(0)]
    kinds: list[NDArray[np.intp]] = [np.zeros(0, np.intp)]
    if limits.obstacles:
        margin = limits.margin + BOW_FACTOR * np.maximum(bow[:-1], bow[1:]) + PREDICTION_MARGIN
        step, normal, bound, which = obstacle_rows(limits.obstacles, prev[:, :2], margin, sides)
        coef = np.zeros((step.size, nx))
        coef[:, :2] = -normal  # n·p[step] >= bound  <=>  −n·p[step] <= −bound
        steps.append(step)
        coefs.append(coef)
        bounds.append(-bound)
        kinds.append(which)
    wstep, coord, sb = limits.workspace_rows(prev, BOW_FACTOR * bow)
    if wstep.size:
        coef = np.zeros((wstep.size, nx))
        coef[np.arange(wstep.size), coord] = sb[:, 0]
        steps.append(wstep)
        coefs.append(coef)
        bounds.append(sb[:, 1])
        kinds.append(np.full(wstep.size, WORKSPACE, np.intp))
    nu = u.size
    C, d = np.zeros((0, r * nu)), np.zeros(0)
    tail = 0
    if limits.forces:
        C, d, tail = _drive_rows(limits, model, window, prev, u, f_prev, incremental, dt)
        kinds.append(np.full(d.size, DRIVES, np.intp))
    return PlanRows(np.concatenate(steps).astype(np.intp), np.vstack(coefs), np.concatenate(bounds), C, d,
                    np.concatenate(kinds), tail)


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


def _drive_rows(limits: PlanLimits, model: ControllerModel, window: PlanWindow, prev: Array, u: Array,
                f_prev: Array | None, incremental: bool, dt: float) -> tuple[Array, Array, int]:
    """Drive-force and rate rows of every move, and the rate rows of the step into the hold.

    The force of move j is ``P u_j + f0(y_j)`` at the pose y_j where it acts: step j
    (absolute, held over [j, j+1)) or step j + 1 (incremental, u(t) reaches u_j there). f0 is
    taken at the previous plan's pose p, except for the first :data:`LINEARIZED_MOVES` moves:
    there ``f0(p) + ∂f0/∂y (y_j(U) − p)`` with y_j(U) this solve's prediction, so the force of
    the executed move is exact to second order in the change of plan and the one-step
    prediction error (absolute: move 0 acts at the current pose, exact). After the last move
    the hold commands f0(y_N) (linearized the same way): its step from the last planned force
    is a rate row too. P is taken at the current pose (drive inputs: P = I everywhere).

    ``∂f0/∂y · y_s(U)`` is ``K U + ∂f0/∂y · Aˢ x`` with K the rows over U of the state rows
    with coefficients ∂f0/∂y at step s (:meth:`PlanWindow.response
    <gpcbench.planning.window.PlanWindow.response>`): O(M) per linearized pose, no dense
    prediction of the window. Returns C, d and the number of hold rows at the end of them.
    """
    r, M, nx = window.r, window.M, window.nx
    nu, ny = u.size, prev.shape[1]
    dc = limits.drive_rows(nu, r, incremental, dt)
    P, _ = actuator_map(model, prev[0].copy(), nu)
    poses = prev[1:] if incremental else prev[:-1]
    offsets = np.array([actuator_map(model, p.copy(), nu)[1] for p in poses])
    n = offsets.shape[1]
    rate = limits.drive_force_rate_max is not None
    # The linearized moves j at their steps (j + 1 incremental, j absolute), then (rate limit) the hold at r.
    moves = list(range(0 if incremental else 1, min(r, LINEARIZED_MOVES)))
    at = [(j + 1 if incremental else j, poses[j]) for j in moves] + ([(r, prev[r])] if rate else [])
    coef = np.zeros((len(at) * n, nx))
    for k, (_, pose) in enumerate(at):
        coef[k * n : (k + 1) * n, :ny] = _gravity_jacobian(model, pose.copy(), nu)
    Kall, free = window.response(np.repeat(np.array([s for s, _ in at], np.intp), n), coef)
    Kall, free = Kall.reshape(len(at), n, M), free.reshape(len(at), n)
    lin = [coef[k * n : (k + 1) * n, :ny] @ pose for k, (_, pose) in enumerate(at)]  # ∂f0/∂y · p
    # K[j]: ∂(force of move j)/∂U through its pose (zero where f0 is taken at p).
    K = np.zeros((r, n, M))
    for k, j in enumerate(moves):
        offsets[j] += free[k] - lin[k]
        K[j] = Kall[k]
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
    if not rate:
        return C, d, 0
    dK = K.copy()
    dK[1:] -= K[:-1]
    rows[:, 2] += dK
    rows[:, 3] -= dK
    # Into the hold: |f0(y_N) − F_last| <= rate δ, F_last = rows[r−1, 0]·U + f_last.
    f_last = offsets[-1] + ((u if P is None else P @ u) if incremental else 0.0)
    hold = actuator_map(model, prev[r].copy(), nu)[1] + free[-1] - lin[-1]
    step_lin = Kall[-1] - rows[r - 1, 0]
    step_const = hold - f_last
    assert dc.rate_dt is not None
    rate_dt = float(dc.rate_dt[0]) - (LIMIT_RESERVE * full[1] if r > 1 else 0.0)
    return (np.vstack([C, step_lin, -step_lin]), np.concatenate([d, rate_dt - step_const, rate_dt + step_const]),
            2 * n)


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
