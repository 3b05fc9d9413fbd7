"""The result of a plan (:class:`PlanResult`) and the extra columns of its trajectory file.

The module takes arrays and plain parameters (no config, MCAP or matplotlib).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_choice, check_int, check_real
from gpcbench.control.gpc import VARIANTS

if TYPE_CHECKING:
    from gpcbench.planning.constraints import PlanLimits
    from gpcbench.robot import SlidingStar

__all__ = ["ARRIVALS", "PlanResult", "drive_columns", "input_taper", "model_order"]

#: Arrival profiles of the planner (see :func:`input_taper`).
ARRIVALS = ("smooth", "paper")

Array = NDArray[np.float64]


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



def input_taper(n: int, order: int, arrival: str = "smooth") -> Array:
    """Relative input weight of every move of an N_max-sample plan.

    Parameters
    ----------
    n : int >= 1
        N_max [samples].
    order : {2, 3}
        Model order k.
    arrival : {"smooth", "paper"}, optional
        ``"paper"``: all ones, the paper's λu on every move (eq. 31). ``"smooth"`` (default):
        the same for k = 3; for k = 2 move j (held over [jδ, (j+1)δ]) is weighted by
        1/√φ_j, φ_j = 4 s_j (1 − s_j), s_j = (j + ½)/N_max.

    Returns
    -------
    (n,) ndarray
        Factors of λu (1 in the middle of the motion for k = 2, "smooth").

    Notes
    -----
    For k = 2 the input is the held acceleration, and minimum Σu² with the end at rest makes
    it linear in time: ±6 D/T² at both ends, so the acceleration steps from rest at the start
    and into the hold at the end (the cubic 3s² − 2s³). Minimizing Σ u_j²/φ_j instead gives
    u_j = φ_j (α + β j): in the continuous limit ü ∝ s(1 − s)(1 − 2s), the quintic
    10s³ − 15s⁴ + 6s⁵ of the incremental plan, whose acceleration is zero at both ends. The
    last move is then O(1/N_max) of the peak, the size of one sample-to-sample change, and the
    peak acceleration is 5.77 D/T² instead of 6 D/T². The weights are by absolute move index,
    so every shrinking-horizon solve keeps the tail of the first one's criterion.

    Examples
    --------
    >>> input_taper(4, 2).round(4).tolist()
    [1.5119, 1.0328, 1.0328, 1.5119]
    >>> input_taper(4, 3).tolist()
    [1.0, 1.0, 1.0, 1.0]
    """
    n = check_int("n", n, 1)
    if order == 3 or check_choice("arrival", arrival, ARRIVALS) == "paper":
        return np.ones(n)
    s = (np.arange(n) + 0.5) / n
    return np.asarray(1.0 / np.sqrt(4.0 * s * (1.0 - s)), dtype=float)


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
        Seconds per stage (:data:`~gpcbench.control.gpc.SOLVE_STAGES`) of every solve.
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
    fine_t : (n·s+1,) ndarray
        Times of the integrator's sub-steps [s] (s = ``substeps`` per sample).
    fine_pos : (n·s+1, ny) ndarray
        The simulated pose at every sub-step: the planned path between the samples.
    limits : PlanLimits or None
        Obstacles, clearance, footprint, workspace and drive limits the plan respected.
    active_rows : (n_solves, n_obstacles + 2) ndarray of int
        Active constraint rows of every solve: per obstacle, then workspace, then drive limits.
    arrival : str
        ``"smooth"`` or ``"paper"`` (:func:`~gpcbench.planning.shrinking.input_taper`).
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
    fine_t: Array
    fine_pos: Array
    limits: PlanLimits | None = None
    active_rows: NDArray[np.intp] | None = None
    arrival: str = "paper"

    @property
    def order(self) -> int:
        """Model order k."""
        return model_order(self.variant)

    @property
    def reference_order(self) -> int:
        """Model order of the integrator chain whose minimum-energy progress the plan follows.

        2 (the cubic 3s² − 2s³) only for the absolute plan with the paper's arrival; 3 (the
        quintic 10s³ − 15s⁴ + 6s⁵) for the incremental plan and the smooth absolute one.
        """
        return 2 if self.order == 2 and self.arrival == "paper" else 3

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
            The plan ends at rest (its end velocity and acceleration are the terminal
            criterion's), so the rest continues it without a jump.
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
