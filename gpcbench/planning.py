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

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from threadpoolctl import threadpool_limits

from gpcbench._validate import check_array, check_choice, check_int, check_real
from gpcbench.control.gpc import SOLVE_STAGES, VARIANTS, ControllerModel, GPCController
from gpcbench.errors import SimulationError
from gpcbench.integrate import rk4

if TYPE_CHECKING:
    from gpcbench.robot import SlidingStar

__all__ = [
    "SOLVE_STAGES",
    "PlanResult",
    "drive_columns",
    "model_order",
    "plan_schedule",
    "plan_trajectory",
    "robot_dynamics",
]

Array = NDArray[np.float64]
#: ``dynamics(y, ydot, u) -> yddot``: the simulated (true) model of the planner.
Dynamics = Callable[[Array, Array, Array], ArrayLike]


def model_order(variant: str) -> int:
    """Model order k of a GPC variant: 2 (absolute, [y, ẏ]) or 3 (incremental, [y, ẏ, ÿ]).

    Parameters
    ----------
    variant : {"absolute", "incremental"}
        GPC variant.

    Returns
    -------
    int
        k, the number of terminal output rows kept in the criterion (paper eq. 31).

    Raises
    ------
    ValueError
        For an unknown variant.

    Examples
    --------
    >>> model_order("incremental")
    3
    """
    return 2 if check_choice("variant", variant, VARIANTS) == "absolute" else 3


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
        F = ``model.to_actuator(u, y)`` [m/s², m/s², rad/s²].
    """

    def dynamics(y: Array, ydot: Array, u: Array) -> Array:
        return np.asarray(robot.acceleration(y, ydot, model.to_actuator(u, y)), dtype=float)

    return dynamics


@dataclass(frozen=True)
class PlanResult:
    """A planned trajectory: the simulated outputs of the planning GPC.

    Attributes
    ----------
    t : (n+1,) ndarray
        Sample times 0, δ, …, N_max δ [s] (n = N_max).
    pos, vel, acc : (n+1, ny) ndarray
        Planned pose [m, m, rad], velocity and acceleration at the samples. Absolute
        variant: the input is held over a sample, so the acceleration jumps at the samples;
        ``acc`` is the mean of its two one-sided values (zero input before t = 0 and after
        t_n). Incremental variant: the input is continuous and so is ``acc``.
    u : (n+1, nu) ndarray
        GPC input at the samples (drive forces above the gravity share, [N]). Absolute: the
        value held over [t_i, t_i+1); ``u[n] = 0`` (the hold). Incremental: u(t_i), linear
        in between.
    du : (n, nu) ndarray or None
        Incremental variant: the input rate ũ = u̇ held over each sample [N/s]; else None.
    actuator : (n+1, n_act) ndarray
        Actuator command ``model.to_actuator(u[i], pos[i])``, the planned drive forces [N].
    horizons, insensitivity, last_rows : (n_solves,) ndarray of int
        N, N_o and the last output row of every solve (:func:`plan_schedule`).
    cost : (n_solves,) ndarray
        Criterion at the optimum of every solve.
    stage_times : (n_solves, 5) ndarray
        Seconds per stage (:data:`SOLVE_STAGES`) of every solve.
    start, end : (ny,) ndarray
        Start and end pose.
    dt : float
        Sample time δ [s].
    variant : str
        "absolute" or "incremental".
    shrinking : bool
        Whether the horizon shrank (eq. 32) or one sequence was applied open loop.
    min_horizon : int
        N_min [samples].
    hold_actuator : (n_act,) ndarray
        Actuator command that holds the final pose at rest, ``model.to_actuator(0, pos[n])``.
    """

    t: Array
    pos: Array
    vel: Array
    acc: Array
    u: Array
    du: Array | None
    actuator: Array
    horizons: NDArray[np.intp]
    insensitivity: NDArray[np.intp]
    last_rows: NDArray[np.intp]
    cost: Array
    stage_times: Array
    start: Array
    end: Array
    dt: float
    variant: str
    shrinking: bool
    min_horizon: int
    hold_actuator: Array

    @property
    def order(self) -> int:
        """Model order k."""
        return model_order(self.variant)

    @property
    def max_horizon(self) -> int:
        """N_max [samples], the number of planned moves."""
        return int(self.t.size - 1)

    @property
    def duration(self) -> float:
        """Planned motion time N_max δ [s]."""
        return float(self.t[-1])

    @property
    def terminal_error(self) -> Array:
        """``pos[-1] - end`` at step N_max, (ny,) [m, m, rad]."""
        return np.asarray(self.pos[-1] - self.end, dtype=float)

    def with_hold(self, hold: float) -> dict[str, Array]:
        """Return the planned samples followed by a rest at the final pose.

        Parameters
        ----------
        hold : float >= 0
            Rest time after N_max δ [s], rounded to whole samples.

        Returns
        -------
        dict of str to ndarray
            ``t`` (m,), ``pos``, ``vel``, ``acc`` (m, ny) and ``actuator`` (m, n_act) with
            m = N_max + 1 + round(hold / δ): the rest samples repeat ``pos[-1]`` with zero
            velocity and acceleration and the holding command :attr:`hold_actuator`.
        """
        m = int(round(check_real("hold", hold, lo=0.0, unit="s") / self.dt))
        t = self.dt * np.arange(self.t.size + m)
        rest = np.zeros((m, self.pos.shape[1]))
        return {
            "t": t,
            "pos": np.vstack([self.pos, np.tile(self.pos[-1], (m, 1))]),
            "vel": np.vstack([self.vel, rest]),
            "acc": np.vstack([self.acc, rest]),
            "actuator": np.vstack([self.actuator, np.tile(self.hold_actuator, (m, 1))]),
        }


def _rk4(dyn: Dynamics, y: Array, v: Array, u0: Array, du: Array | None, dt: float,
         substeps: int) -> tuple[Array, Array]:
    """Integrate ÿ = dyn(y, ẏ, u(τ)) over one sample, u(τ) = u0 (+ τ du), by :func:`gpcbench.integrate.rk4`."""
    n, h = y.size, dt / substeps

    def f(s: list[float], u: Array) -> list[float]:
        acc = np.asarray(dyn(np.array(s[:n]), np.array(s[n:]), u), dtype=float)
        return s[n:] + acc.tolist()

    if du is None:
        inputs = [(u0, u0, u0)] * substeps
    else:
        inputs = [(u0 + (i * h) * du, u0 + (i * h + 0.5 * h) * du, u0 + (i * h + h) * du)
                  for i in range(substeps)]
    s = rk4(f, [*y.tolist(), *v.tolist()], h, inputs)
    return np.array(s[:n]), np.array(s[n:])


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
        λy, square-root weight of the k terminal output differences [1/m, 1/m, 1/rad].
    input_weight : float or (nu,) array_like >= 0, optional
        λu, square-root weight of every input of the horizon [1/N] (incremental: [s/N]);
        default 1e-7, which against λy = 1 makes the terminal constraint effectively hard.
    dynamics : callable, optional
        ``dynamics(y, ydot, u) -> yddot`` simulated between samples (default: the model,
        ``f(y, ẏ) + g(y) u``); :func:`robot_dynamics` gives M(y) ÿ + c + G = Jᵀ F.
    substeps : int >= 1, optional
        RK4 steps per sample (default 10).
    discretization : {"series", "zoh"}, optional
        Discretization of the model (eq. 15; default the truncated series).
    series_order : int >= 1, optional
        Series order K (default 12).
    kappa : float > 0, optional
        κ of the difference linearization (default 1e-8).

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
    SimulationError
        (a ``RuntimeError``) if the model or the simulation produces non-finite values.

    Notes
    -----
    Solve i is :meth:`GPCController.solve <gpcbench.control.gpc.GPCController.solve>` of one
    controller, the closed loop's pipeline (eqs. 4-30), on the window (N, N_o, last) of
    :func:`plan_schedule` with w = end and N moves (eq. 31); the first move is applied
    (shrinking) or the whole sequence (one shot).

    Between samples the model is simulated by RK4 with the input held (absolute) or
    ramped at the rate ũ (incremental, as the ZOH of ũ in the model assumes). For a double
    integrator with a hard terminal constraint the optimal input is linear in time and the
    position follows 3s² − 2s³ (s = t / (N_max δ)); a triple integrator gives 10s³ − 15s⁴ +
    6s⁵ (:func:`gpcbench.plan.progress.reference_progress`). In discrete time the terminal
    rows are y(N−k+1..N), which leaves an O(1/N_max) deviation from these polynomials.

    Examples
    --------
    >>> import numpy as np
    >>> class DoubleIntegrator:
    ...     ny = nu = 1
    ...     def drift(self, y, v): return np.zeros(1)
    ...     def input_matrix(self, y): return np.eye(1)
    ...     def to_actuator(self, u, y): return u
    >>> plan = plan_trajectory(DoubleIntegrator(), [0.0], [1.0], 0.02, 50, 5, input_weight=1e-8)
    >>> round(float(plan.pos[-1, 0]), 9), round(float(plan.pos[25, 0]), 3)
    (1.0, 0.511)
    """
    N_s, No_s, last_s = plan_schedule(max_horizon, min_horizon, model_order(variant), shrinking)
    # The closed loop's GPC pipeline; its own window is the first solve's (N_max, N_max − k).
    ctrl = GPCController(
        model, dt, prediction_horizon=int(N_s[0]), insensitivity_horizon=int(No_s[0]),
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
    n, n_solves = int(last_s[0]), N_s.size
    pos, vel = np.empty((n + 1, ny)), np.empty((n + 1, ny))
    acc_right = np.empty((n + 1, ny))  # acceleration just after each sample
    u_all = np.zeros((n + 1, nu))
    du_all = np.zeros((n, nu)) if incremental else None
    cost = np.empty(n_solves)
    stage_times = np.zeros((n_solves, len(SOLVE_STAGES)))
    y, v = y0.copy(), np.zeros(ny)
    u = np.zeros(nu)  # GPC input; the incremental state starts at rest with ÿ = 0
    sequence = np.zeros((0, nu))
    # One BLAS thread: the small QR solves are several times slower with more (DESIGN.md).
    with threadpool_limits(limits=1, user_api="blas"):
        for i in range(n):
            pos[i], vel[i] = y, v
            if incremental:
                acc_right[i] = accel(y, v, u)
            if i < n_solves:
                N, No, last = int(N_s[i]), int(No_s[i]), int(last_s[i])
                # [y, ẏ] or [y, ẏ, ÿ] with ÿ of the simulated dynamics; criterion rows
                # No+1..last: the terminal window ends at N_max (plan_schedule).
                x = np.concatenate([y, v, acc_right[i]] if incremental else [y, v])
                try:
                    if not np.all(np.isfinite(x)):
                        raise SimulationError("non-finite acceleration")
                    sol = ctrl.solve(x, np.tile(y_end, last - No), window=(N, No, last))
                except SimulationError as exc:
                    raise SimulationError(f"planning solve {i} (N = {N}) produced non-finite values") from exc
                cost[i] = sol.cost
                stage_times[i] = [sol.stage_times[name] for name in SOLVE_STAGES]
                sequence = sol.sequence
            move = sequence[0 if i < n_solves else i]  # one shot: the first sequence, open loop
            if du_all is not None:
                du_all[i] = move
                u_all[i] = u
                y, v = _rk4(dynamics, y, v, u, move, dt, substeps)
                u = u + dt * move
            else:
                u_all[i] = move
                acc_right[i] = accel(y, v, move)
                y, v = _rk4(dynamics, y, v, move, None, dt, substeps)
            if not (np.all(np.isfinite(y)) and np.all(np.isfinite(v))):
                raise SimulationError(f"planning simulation diverged at step {i + 1}")

    pos[n], vel[n] = y, v
    if incremental:
        u_all[n] = u
        acc = np.vstack([acc_right[:n], accel(y, v, u)])
    else:
        # u is held over a sample: mean of the one-sided accelerations, zero input outside.
        rest = np.zeros(nu)
        acc_right[n] = accel(y, v, rest)
        acc_left = np.array([accel(pos[i], vel[i], u_all[i - 1] if i else rest) for i in range(n + 1)])
        acc = 0.5 * (acc_left + acc_right)
    actuator = np.array([np.asarray(model.to_actuator(u_all[i], pos[i]), dtype=float)
                         for i in range(n + 1)])
    hold_actuator = np.asarray(model.to_actuator(np.zeros(nu), pos[n]), dtype=float)
    t: Array = dt * np.arange(n + 1, dtype=float)
    for arr in (t, pos, vel, acc, u_all, du_all, actuator, cost, stage_times, y0, y_end, N_s, No_s,
                last_s, hold_actuator):
        if arr is not None:
            arr.setflags(write=False)
    return PlanResult(
        t=t, pos=pos, vel=vel, acc=acc, u=u_all, du=du_all, actuator=actuator,
        horizons=N_s, insensitivity=No_s, last_rows=last_s, cost=cost, stage_times=stage_times,
        start=y0, end=y_end, dt=dt, variant=ctrl.variant, shrinking=bool(shrinking),
        min_horizon=int(min_horizon), hold_actuator=hold_actuator,
    )


def drive_columns(robot: SlidingStar, pos: ArrayLike, actuator: ArrayLike) -> dict[str, Array]:
    """Extra trajectory-file columns: drive positions and planned drive forces.

    Parameters
    ----------
    robot : SlidingStar
        Robot whose inverse kinematics gives the drive positions.
    pos : (m, 3) array_like
        Planned poses [m, m, rad].
    actuator : (m, 4) array_like
        Planned drive forces [N].

    Returns
    -------
    dict of str to (m,) ndarray
        ``q1..q4`` [m] then ``F1..F4`` [N], in that order (the columns of trajectory.csv
        after the standard ones).
    """
    p = check_array("pos", pos, (None, 3))
    forces = check_array("actuator", actuator, (p.shape[0], 4))
    q = np.array([robot.inverse_kinematics(row) for row in p]).reshape(-1, 4)
    cols = {f"q{j + 1}": q[:, j] for j in range(4)}
    cols.update({f"F{j + 1}": forces[:, j] for j in range(4)})
    return cols
