"""Quadratically-optimal trajectory planning with a shrinking horizon (paper §3.3).

GPC is run on the controller's model, in simulation, from a start pose at rest towards a
constant end pose, with N = N_max and N_o = N − k (k the model order: 2 for the absolute
model [y, ẏ], 3 for the incremental model [y, ẏ, ÿ]). Only the last k predicted outputs
and the inputs over the whole horizon enter the criterion (paper eq. 31): a soft terminal
constraint plus minimum input energy, "dead-beat control spread in time". The simulated
outputs are the planned trajectory.

For a linear model the optimal sequence is computed once and applied open loop
(``shrinking=False``). For the nonlinear robot it is recomputed every sample with the model
re-composed at the planned state and the horizon shrinking N := N_max, N_max − 1, …, N_min
(eq. 32); see :func:`plan_schedule` for what happens after N_min.

The module takes arrays and plain parameters (no config, MCAP or matplotlib).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from threadpoolctl import threadpool_limits

from gpcbench._validate import check_array, check_choice, check_int
from gpcbench.control.constrained import actuator_map
from gpcbench.control.gpc import SOLVE_STAGES, ControllerModel, GPCController
from gpcbench.control.model import RobotModel
from gpcbench.errors import SimulationError
from gpcbench.integrate import rk4
from gpcbench.planning.constraints import BOW_FACTOR, PlanBlocked, PlanLimits, blocked, check_ends, solve_rows, walled
from gpcbench.planning.detour import detour_sides, first_guess, push_out
from gpcbench.planning.result import ARRIVALS, PlanResult, input_taper, model_order
from gpcbench.planning.window import PlanWindow, row_keys

if TYPE_CHECKING:
    from gpcbench.robot import SlidingStar

__all__ = ["PlanBlocked", "plan_schedule", "plan_trajectory", "robot_dynamics"]

Array = NDArray[np.float64]
#: ``dynamics(y, ydot, u) -> yddot``: the simulated (true) model of the planner.
Dynamics = Callable[[Array, Array, Array], ArrayLike]


def plan_schedule(
    max_horizon: int, min_horizon: int, order: int, shrinking: bool = True
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """Horizons of every planning solve (paper eq. 32).

    Parameters
    ----------
    max_horizon : int
        N_max [samples], the length of the planned motion; > `min_horizon` is not required,
        ``min_horizon <= max_horizon`` is.
    min_horizon : int
        N_min [samples], > `order`.
    order : int
        Model order k (2 or 3).
    shrinking : bool, optional
        True (default): one solve per sample, i = 0..N_max−1. False: one solve at i = 0.

    Returns
    -------
    N : (n_solves,) ndarray of int
        Prediction horizon of solve i.
    No : (n_solves,) ndarray of int
        Insensitivity horizon: output rows No+1.. enter the criterion.
    last : (n_solves,) ndarray of int
        Last output row in the criterion (``No < last <= N``).

    Notes
    -----
    The terminal window is the k samples ending at the absolute time N_max, and it stays
    there for every solve, so the end pose is due at step N_max:

    - i = 0..N_max−N_min: N = N_max − i, N_o = N − k, rows N_o+1..N (eq. 32: N_o tracks N,
      so the window does not move while N shrinks);
    - i = N_max−N_min+1..N_max−1: N stays N_min, as the paper prescribes, but the window
      stays at N_max: rows max(1, N_max−i−k+1)..N_max−i. Keeping the paper's N_o = N_min − k
      here would push the end window to i + N_min, past N_max, so the end would be
      approached ever more slowly and never be reached at N_max. Inputs beyond the window
      only carry their penalty, so they are zero, and each solve is the exact tail of the
      first one: for a linear model the shrinking plan equals the one-shot plan.

    Examples
    --------
    >>> N, No, last = plan_schedule(6, 4, 2)
    >>> N.tolist(), No.tolist(), last.tolist()
    ([6, 5, 4, 4, 4, 4], [4, 3, 2, 1, 0, 0], [6, 5, 4, 3, 2, 1])
    """
    order = check_int("order k", order, 1)
    min_horizon = check_int("min_horizon N_min", min_horizon, order + 1, None, f"> k = {order}")
    max_horizon = check_int(
        "max_horizon N_max", max_horizon, min_horizon, None, f">= min_horizon ({min_horizon})"
    )
    i = np.arange(max_horizon if shrinking else 1)
    remaining = max_horizon - i
    N = np.maximum(remaining, min_horizon)
    No = np.maximum(remaining - order, 0)
    return N, No, remaining


def robot_dynamics(robot: SlidingStar, model: ControllerModel) -> Dynamics:
    """Forward dynamics of the robot driven through the model's actuator map.

    Parameters
    ----------
    robot : SlidingStar
        The robot to simulate (normally the nominal one the model is built on).
    model : ControllerModel
        Supplies ``to_actuator(u, y)``, the drive forces F for the GPC input u.

    Returns
    -------
    callable
        ``dynamics(y, ydot, u) -> yddot``: ÿ from M(y) ÿ + c(y, ẏ) + G(y) = Jᵀ F with
        F = ``model.to_actuator(u, y)`` [m/s², m/s², rad/s²], as 3 floats.

    Notes
    -----
    The scalar forward dynamics of the robot (:meth:`SlidingStar.accelerations`), without the
    array checks of :meth:`SlidingStar.acceleration` (the planner's RK4 calls it 40 times a
    sample). When the model is the robot's own with drive inputs and exact gravity feed-forward
    (F = u + F_g, Jᵀ F_g = G: the planner's nominal model), the gravity terms cancel and
    ÿ = M⁻¹ (Jᵀ u − c) is evaluated without forming F_g.

    Examples
    --------
    >>> from gpcbench.control.model import RobotModel
    >>> from gpcbench.robot import SlidingStar
    >>> robot = SlidingStar()
    >>> dyn = robot_dynamics(robot, RobotModel(robot, inputs="drives", gravity_scale=1.0))
    >>> y, v, u = np.array([0.01, 0.02, 0.1]), np.array([0.1, 0.0, 0.2]), np.ones(4)
    >>> F = RobotModel(robot, inputs="drives", gravity_scale=1.0).to_actuator(u, y)
    >>> bool(np.allclose(dyn(y, v, u), robot.acceleration(y, v, F), rtol=1e-12, atol=1e-12))
    True
    """
    cancels = (isinstance(model, RobotModel) and model.robot is robot and model.inputs == "drives"
               and model.gravity_feedforward and model.gravity_scale == 1.0)

    def dynamics(y: Array, ydot: Array, u: Array) -> tuple[float, float, float]:
        x, z, psi = y.tolist()
        xd, zd, psid = ydot.tolist()
        if cancels:
            return robot.accelerations(x, z, psi, xd, zd, psid, u.tolist(), gravity=False)
        forces = np.asarray(model.to_actuator(u, y), dtype=float).tolist()
        return robot.accelerations(x, z, psi, xd, zd, psid, forces)

    return dynamics


#: Time scale [s] of the terminal velocity and acceleration rows: with λy = 1, λu = 1e-7 the plan
#: ends below 1e-7 m/s (1 s left ~1.5e-6 m/s on the incremental obstacle example).
TERMINAL_TIME = 10.0
def _rk4(dyn: Dynamics, y: Array, v: Array, u0: Array, du: Array | None, dt: float,
         substeps: int) -> tuple[Array, Array, Array]:
    """Integrate ÿ = dyn(y, ẏ, u(τ)) over one sample, u(τ) = u0 (+ τ du), by :func:`gpcbench.integrate.rk4`.

    Returns the pose and velocity at the end and the pose after each sub-step, (substeps, ny).
    """
    n, h = y.size, dt / substeps

    def f(s: list[float], u: Array) -> list[float]:
        acc = np.asarray(dyn(np.array(s[:n]), np.array(s[n:]), u), dtype=float)
        return s[n:] + acc.tolist()

    s = [*y.tolist(), *v.tolist()]
    path = np.empty((substeps, n))
    for i in range(substeps):
        if du is None:
            inputs = [(u0, u0, u0)]
        else:
            inputs = [(u0 + (i * h) * du, u0 + (i * h + 0.5 * h) * du, u0 + (i * h + h) * du)]
        s = rk4(f, s, h, inputs)
        path[i] = s[:n]
    return np.array(s[:n]), np.array(s[n:]), path


def plan_trajectory(
    model: ControllerModel,
    start: ArrayLike,
    end: ArrayLike,
    dt: float,
    max_horizon: int,
    min_horizon: int = 12,
    *,
    variant: str = "absolute",
    shrinking: bool = True,
    output_weight: ArrayLike = 1.0,
    input_weight: ArrayLike = 1e-7,
    dynamics: Dynamics | None = None,
    substeps: int = 10,
    discretization: str = "series",
    series_order: int = 12,
    kappa: float = 1e-8,
    limits: PlanLimits | None = None,
    arrival: str = "smooth",
) -> PlanResult:
    """Plan a quadratically-optimal move from `start` to `end` (paper §3.3, eqs. 31-32).

    Parameters
    ----------
    model : ControllerModel
        The controller's model ÿ = f(y, ẏ) + g(y) u (``ny``, ``nu``, ``drift``,
        ``input_matrix``, ``to_actuator``), e.g. :class:`~gpcbench.control.model.RobotModel` of the
        nominal robot.
    start, end : (ny,) array_like
        Start pose (at rest) and end pose [m, m, rad].
    dt : float > 0
        Sample time δ [s].
    max_horizon : int
        N_max [samples]: the move takes N_max δ seconds.
    min_horizon : int in k+1..N_max, optional
        N_min [samples] (default 12; the paper: k < N_min < ~20).
    variant : {"absolute", "incremental"}, optional
        Model [y, ẏ] with input u (k = 2, eq. 14), or [y, ẏ, ÿ] with input ũ = u̇ (k = 3,
        eqs. 18-22).
    shrinking : bool, optional
        True (default): re-plan every sample with the shrinking horizon (eq. 32). False: one
        solve on the model frozen at the start, applied open loop.
    output_weight : float or (ny,) array_like >= 0, optional
        λy, square-root weight of the terminal state at N_max: the pose [1/m, 1/m, 1/rad];
        the velocity and (incremental) the acceleration are weighted by
        :data:`TERMINAL_TIME` λy and :data:`TERMINAL_TIME`² λy.
    input_weight : float or (nu,) array_like > 0, optional
        λu, square-root weight of every input of the horizon [1/N] (incremental: [s/N]);
        default 1e-7, which against λy = 1 makes the terminal constraint effectively hard.
    dynamics : callable, optional
        ``dynamics(y, ydot, u) -> yddot`` simulated between samples (default: the model,
        ``f(y, ẏ) + g(y) u``); :func:`robot_dynamics` gives M(y) ÿ + c + G = Jᵀ F.
    substeps : int >= 1, optional
        RK4 steps per sample (default 10); the poses after each are :attr:`PlanResult.fine_pos`.
    discretization : {"series", "zoh"}, optional
        Discretization of the model (eq. 15; default the truncated series).
    series_order : int >= 1, optional
        Series order K (default 12).
    kappa : float > 0, optional
        κ of the difference linearization (default 1e-8).
    limits : PlanLimits, optional
        Obstacles (with clearance and footprint), workspace and drive-force/rate limits, as
        hard constraints of every solve (:mod:`~gpcbench.planning.constraints`).
    arrival : {"smooth", "paper"}, optional
        ``"smooth"`` (default): the absolute plan's moves are weighted by :func:`input_taper`,
        so its acceleration is zero at the start and into the hold (the quintic progress);
        ``"paper"``: λu on every move, the paper's minimum-energy plan (the cubic, whose
        acceleration steps into the hold). The incremental plan is the same with both.

    Returns
    -------
    PlanResult
        Planned samples, drive forces, horizons and costs.

    Raises
    ------
    DimensionError
        (a ``ValueError``) for wrongly shaped poses or weights.
    ValueError
        For non-finite poses, negative weights, or horizons outside k < N_min <= N_max.
    PlanBlocked
        (a :class:`~gpcbench.errors.SimulationError`) when a solve has no point meeting the limits.
    SimulationError
        (a ``RuntimeError``) if the model or the simulation produces non-finite values.

    Notes
    -----
    Solve i takes the discrete model of the closed loop's pipeline at the planned state
    (:meth:`GPCController.discrete_model <gpcbench.control.gpc.GPCController.discrete_model>`,
    eqs. 4-15), predicts the r = N_max − i remaining samples (eqs. 23-24) and minimizes the
    criterion of eq. 31 with the terminal window at N_max (:func:`plan_schedule`) by
    :class:`~gpcbench.planning.window.PlanWindow`: the controller's square-root QP
    (:func:`~gpcbench.control.qp.solve_constrained`) in the subspace that holds the optimum,
    O(r) per solve, with only the rows the optimum violates formed over the moves (the
    previous solve's active rows as the warm start). The window holds the k terminal
    quantities of the state at N_max — the pose, its velocity and (incremental) its
    acceleration, all to rest — so the plan arrives at rest and the hold continues it
    without a jump. Moves after the window only carry their penalty, so they are zero, and
    each solve has the r moves that act on it (the paper's N = N_min floor changes nothing).

    Between samples the model is simulated by RK4 with the input held (absolute) or
    ramped at the rate ũ (incremental, as the ZOH of ũ in the model assumes). For a double
    integrator with a hard terminal constraint the optimal input is linear in time and the
    position follows 3s² − 2s³ (s = t / (N_max δ)); a triple integrator gives 10s³ − 15s⁴ +
    6s⁵ (:func:`gpcbench.plan.progress.reference_progress`), within O(1/N_max).

    With obstacles the rows are re-linearized about the previous solve's plan every sample
    (sequential convex programming); the first solve's "previous plan" is the straight line
    pushed around the obstacles (:mod:`~gpcbench.planning.detour`).

    Examples
    --------
    >>> import numpy as np
    >>> class DoubleIntegrator:
    ...     ny = nu = 1
    ...     def drift(self, y, v): return np.zeros(1)
    ...     def input_matrix(self, y): return np.eye(1)
    ...     def to_actuator(self, u, y): return u
    >>> plan = plan_trajectory(DoubleIntegrator(), [0.0], [1.0], 0.02, 50, 5, input_weight=1e-8)
    >>> round(float(plan.pos[-1, 0]), 9), round(float(plan.pos[25, 0]), 3), bool(abs(plan.vel[-1, 0]) < 1e-9)
    (1.0, 0.5, True)
    """
    order = model_order(variant)
    arrival = check_choice("arrival", arrival, ARRIVALS)
    N_s, No_s, last_s = plan_schedule(max_horizon, min_horizon, order, shrinking)
    # The closed loop's GPC pipeline (linearization, composition, discretization); the windows
    # are solved here (PlanWindow), so the controller's own horizon is one sample (no O(N²) buffers).
    ctrl = GPCController(
        model, dt, prediction_horizon=1,
        output_weight=output_weight, input_weight=input_weight, variant=variant,
        discretization=discretization, series_order=series_order, kappa=kappa,
    )
    y0 = check_array("start", start, (ctrl.ny,)).copy()
    y_end = check_array("end", end, (ctrl.ny,)).copy()
    substeps = check_int("substeps", substeps, 1)
    if dynamics is None:

        def dynamics(y: Array, ydot: Array, u: Array) -> Array:
            return np.asarray(model.drift(y, ydot), dtype=float) + np.asarray(
                model.input_matrix(y), dtype=float) @ u

    def accel(y: Array, v: Array, u: Array) -> Array:
        return np.asarray(dynamics(y, v, u), dtype=float)

    dt, ny, nu, incremental = ctrl.dt, ctrl.ny, ctrl.nu, ctrl.incremental
    qy = np.broadcast_to(np.asarray(output_weight, dtype=float), (ny,))
    qu = np.broadcast_to(np.asarray(input_weight, dtype=float), (nu,))
    terms = order
    # λy on the pose, TERMINAL_TIME λy on the velocity, TERMINAL_TIME² λy on the acceleration at N_max.
    q_term = np.concatenate([qy * TERMINAL_TIME**j for j in range(terms)])
    target = np.concatenate([y_end] + [np.zeros(ny)] * (terms - 1))
    lim = limits if limits is not None and limits.active else None
    n, n_solves = int(last_s[0]), N_s.size
    n_kinds = (len(lim.obstacles) if lim else 0) + 2
    active_rows = np.zeros((n_solves, n_kinds), dtype=np.intp)
    taper = input_taper(n, order, arrival)
    # The first guess follows the progress the criterion gives (the quintic unless k = 2, "paper").
    prev_abs, bow_abs = first_guess(y0, y_end, n, 2 if order == 2 and arrival == "paper" else 3, dt)
    if lim is not None:
        check_ends(lim, y0, y_end)
    sides = np.zeros((0, 2))
    if lim is not None and lim.obstacles:  # the first linearization: the straight line pushed around
        ws = None if lim.workspace is None else np.asarray(lim.workspace, dtype=float)[:2]
        sides, wall = detour_sides(lim.obstacles, y0[:2], y_end[:2], lim.margin, ws)
        if wall is not None:
            raise walled(lim, wall)
        prev_abs[:, :2] = push_out(lim.obstacles, prev_abs[:, :2], sides, lim.margin + BOW_FACTOR * bow_abs)
    # The start is held at rest by the gravity share alone: the first force step counts as a rate.
    f_prev = actuator_map(model, y0.copy(), nu)[1] if lim is not None and lim.forces else None

    pos, vel = np.empty((n + 1, ny)), np.empty((n + 1, ny))
    fine = np.empty((n * substeps + 1, ny))
    acc_right = np.empty((n + 1, ny))  # acceleration just after each sample
    u_all = np.zeros((n + 1, nu))
    du_all = np.zeros((n, nu)) if incremental else None
    cost = np.empty(n_solves)
    stage_times = np.zeros((n_solves, len(SOLVE_STAGES)))
    y, v = y0.copy(), np.zeros(ny)
    u = np.zeros(nu)  # GPC input; the incremental state starts at rest with ÿ = 0
    sequence = np.zeros((0, nu))
    solved_at = 0
    warm_keys = np.zeros(0, np.int64)
    clock = time.perf_counter
    # One BLAS thread: the small QR solves are several times slower with more (DESIGN.md).
    with threadpool_limits(limits=1, user_api="blas"):
        for i in range(n):
            pos[i], vel[i] = y, v
            if incremental:
                acc_right[i] = accel(y, v, u)
            if i < n_solves:
                r, solved_at = int(last_s[i]), i
                xa = np.concatenate([y, v, acc_right[i]] if incremental else [y, v])
                if not np.all(np.isfinite(xa)):
                    raise SimulationError(f"planning solve {i}: non-finite acceleration")
                x, A, B, times = ctrl.discrete_model(xa)
                t3 = clock()
                window = PlanWindow(A, B, x, r, q_term, target, taper[i : i + r, None] * qu)
                if lim is not None:
                    prev = prev_abs[i : i + r + 1].copy()
                    prev[0] = y
                    rows = solve_rows(lim, model, window, prev, bow_abs[i : i + r + 1], sides, u, f_prev,
                                      incremental, dt)
                t4 = clock()
                if lim is not None:
                    keys = row_keys(rows.step, rows.kinds, rows.d.size, r, i, rows.tail)
                    # The previous solve's active rows, and on the path their neighbours (the active
                    # arc along an obstacle moves by about a step a sample).
                    on_path = warm_keys[warm_keys >= 2**32]
                    warm = np.flatnonzero(np.isin(keys, warm_keys))
                    near = np.flatnonzero(np.isin(keys, np.concatenate([on_path - 1, on_path + 1])))
                    res = window.solve(rows.step, rows.coef, rows.bound, rows.C, rows.d, warm, near)
                    kinds, warm_keys = rows.kinds, keys[res.info.active]
                else:
                    res, kinds = window.solve(), np.zeros(0, np.intp)
                t5 = clock()
                U, cost[i], info = res.U, res.cost, res.info
                if not (np.isfinite(cost[i]) and np.all(np.isfinite(U))):
                    raise SimulationError(f"planning solve {i} (N = {r}) produced non-finite values")
                if info.status != "optimal":
                    assert lim is not None
                    raise blocked(lim, int(kinds[info.violated if info.violated is not None else 0]), i, dt)
                if info.active.size:
                    kind = kinds[info.active]  # obstacle k >= 0, WORKSPACE -1, DRIVES -2
                    np.add.at(active_rows[i], np.where(kind >= 0, kind, n_kinds - 3 - kind), 1)
                stage_times[i] = [times["composition"], times["linearization"], times["discretization"],
                                  t4 - t3, t5 - t4]
                sequence = U.reshape(r, nu)
                if lim is not None:
                    X = res.X[1:]
                    prev_abs[i + 1 : i + r + 1] = X[:, :ny]
                    if incremental:
                        a_xz = X[:, 2 * ny : 2 * ny + 2]
                    else:
                        vel_xz = np.vstack([v[:2], X[:, ny : ny + 2]])
                        a_xz = np.diff(vel_xz, axis=0) / dt
                    bow = np.hypot(a_xz[:, 0], a_xz[:, 1]) * dt * dt / 8.0
                    bow_abs[i + 1 : i + r + 1] = np.maximum(bow, np.append(bow[1:], bow[-1]))
            move = sequence[i - solved_at]  # one shot: the first sequence, open loop
            if du_all is not None:
                du_all[i] = move
                u_all[i] = u
                y, v, path = _rk4(dynamics, y, v, u, move, dt, substeps)
                u = u + dt * move
            else:
                u_all[i] = move
                acc_right[i] = accel(y, v, move)
                y, v, path = _rk4(dynamics, y, v, move, None, dt, substeps)
            fine[i * substeps : (i + 1) * substeps + 1] = np.vstack([pos[i], path])
            if not (np.all(np.isfinite(y)) and np.all(np.isfinite(v))):
                raise SimulationError(f"planning simulation diverged at step {i + 1}")
            if f_prev is not None:
                f_prev = np.asarray(model.to_actuator(u if incremental else move, y if incremental else pos[i]),
                                    dtype=float)
    return _result(model, accel, locals_=dict(
        pos=pos, vel=vel, y=y, v=v, u=u, u_all=u_all, du_all=du_all, acc_right=acc_right, n=n, nu=nu, dt=dt,
        incremental=incremental, cost=cost, stage_times=stage_times, y0=y0, y_end=y_end, N_s=N_s, No_s=No_s,
        last_s=last_s, fine=fine, substeps=substeps, variant=ctrl.variant, shrinking=shrinking,
        min_horizon=min_horizon, limits=lim, active_rows=active_rows, arrival=arrival))


def _result(model: ControllerModel, accel: Callable[[Array, Array, Array], Array], locals_: dict) -> PlanResult:
    """Assemble the read-only :class:`PlanResult` from the planning loop's arrays."""
    g = locals_
    pos, vel, u_all, n, nu = g["pos"], g["vel"], g["u_all"], g["n"], g["nu"]
    y, v = g["y"], g["v"]
    pos[n], vel[n] = y, v
    acc_right = g["acc_right"]
    if g["incremental"]:
        u_all[n] = g["u"]
        acc = np.vstack([acc_right[:n], accel(y, v, g["u"])])
    else:
        # u is held over a sample: mean of the one-sided accelerations, zero input outside.
        rest = np.zeros(nu)
        acc_right[n] = accel(y, v, rest)
        acc_left = np.array([accel(pos[i], vel[i], u_all[i - 1] if i else rest) for i in range(n + 1)])
        acc = 0.5 * (acc_left + acc_right)
    actuator = np.array([np.asarray(model.to_actuator(u_all[i], pos[i]), dtype=float) for i in range(n + 1)])
    hold_actuator = np.asarray(model.to_actuator(np.zeros(nu), pos[n]), dtype=float)
    dt = g["dt"]
    t: Array = dt * np.arange(n + 1, dtype=float)
    fine_t: Array = (dt / g["substeps"]) * np.arange(g["fine"].shape[0], dtype=float)
    arrays = (t, pos, vel, acc, u_all, g["du_all"], actuator, g["cost"], g["stage_times"], g["y0"], g["y_end"],
              g["N_s"], g["No_s"], g["last_s"], hold_actuator, fine_t, g["fine"], g["active_rows"])
    for arr in arrays:
        if arr is not None:
            arr.setflags(write=False)
    return PlanResult(
        t=t, pos=pos, vel=vel, acc=acc, u=u_all, du=g["du_all"], actuator=actuator,
        horizons=g["N_s"], insensitivity=g["No_s"], last_rows=g["last_s"], cost=g["cost"],
        stage_times=g["stage_times"], start=g["y0"], end=g["y_end"], dt=dt, variant=g["variant"],
        shrinking=bool(g["shrinking"]), min_horizon=int(g["min_horizon"]), hold_actuator=hold_actuator,
        fine_t=fine_t, fine_pos=g["fine"], limits=g["limits"], active_rows=g["active_rows"],
        arrival=g["arrival"],
    )
