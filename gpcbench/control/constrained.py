"""Drive-force limits of a GPC as linear inequalities on its stacked input sequence.

:class:`DriveConstraints` writes the drive-force box, preload and force-rate limits of a
GPC as ``C U ≤ d`` for either variant (absolute: U holds the inputs; incremental: the rates
ũ, integrated by its cumulative-sum matrix) and solves each sample with the dual active-set
method of :mod:`~gpcbench.control.qp`, warm-started from the previous sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_int, check_real
from gpcbench.control.ldp import one_sided
from gpcbench.control.qp import ActiveSetQP, QPInfo, solve_factored
from gpcbench.control.solve import SquareRootSolver
from gpcbench.errors import DimensionError

__all__ = ["DriveConstraints", "actuator_map"]

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

_NO_ROWS: IntArray = np.zeros(0, np.intp)
_NO_ROWS.setflags(write=False)
_NO_VALUES: Array = np.zeros(0)
_NO_VALUES.setflags(write=False)

#: Every bound is tightened by this [N] (rate rows: [N] per sample) so that the rounding of the
#: solve and of ``u + F_g`` never takes a command past the limit; far below any force resolution.
MARGIN = 1e-9


@dataclass
class DriveConstraints:
    """Drive-force box, preload and rate limits of a GPC, written as ``C U ≤ d``.

    The absolute drive forces of move j are ``F_j = P u_j + f0`` with the affine map
    ``(P, f0)`` of the model's ``to_actuator`` at the current pose (drives: P = I,
    f0 = F_g(y); generalized: P = J (JᵀJ)⁻¹), held over the horizon. Absolute variant:
    u_j is block j of U; incremental: ``u_j = u(k−1) + δ Σ_{i<=j} ũ_i`` (the cumulative-sum
    matrix). Rows, per move j = 0..Nc−1 and drive i: ``F_ij <= upper_i``,
    ``−F_ij <= −lower_i`` and, with a rate limit, ``±(F_ij − F_i,j−1) <= δ·rate_i`` (j = 0
    against the previous command). Moves beyond Nu repeat move Nu−1 (absolute: held;
    incremental: zero increments), so Nc = Nu constrains the whole horizon. Every bound is
    tightened by :data:`MARGIN` = 1e-9 N against rounding.

    Parameters
    ----------
    n_act : int
        Number of drives.
    nu : int
        GPC inputs per move.
    control_horizon : int
        Nu, moves in U.
    incremental : bool
        U holds the rates ũ [N/s].
    dt : float > 0
        Sample time δ [s].
    lower, upper : (n_act,) array_like
        Force bounds [N] (±inf for none); preload already folded in (s_i F_i >= m gives
        ``lower_i = m`` for s_i = +1, ``upper_i = −m`` for s_i = −1).
    rate : float or (n_act,) array_like, optional
        |ΔF_i|/δ limit [N/s]; None for none.
    horizon : int in 1..Nu, optional
        Nc, constrained moves (default Nu).
    soft_weight : float > 0, optional
        Soft constraints with this slack penalty (see :func:`solve_constrained`).

    Examples
    --------
    >>> import numpy as np
    >>> dc = DriveConstraints(n_act=1, nu=1, control_horizon=2, incremental=True, dt=0.1,
    ...                       lower=[-1.0], upper=[1.0])
    >>> C, d = dc.build(None, np.zeros(1), np.array([0.5]), None)
    >>> C.tolist(), (d + 1e-9).round(12).tolist()   # u0 = 0.5 + 0.1 ũ0, u1 = u0 + 0.1 ũ1; MARGIN
    ([[0.1, 0.0], [-0.1, -0.0], [0.1, 0.1], [-0.1, -0.1]], [0.5, 1.5, 0.5, 1.5])
    """

    n_act: int
    nu: int
    control_horizon: int
    incremental: bool
    dt: float
    lower: ArrayLike
    upper: ArrayLike
    rate: ArrayLike | None = None
    horizon: int | None = None
    soft_weight: float | None = None
    _S: Array = field(init=False, repr=False)
    _qp: ActiveSetQP = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n, nu, Nu = (check_int(k, v, 1) for k, v in (("n_act", self.n_act), ("nu", self.nu),
                                                     ("control_horizon", self.control_horizon)))
        self.dt = check_real("dt", self.dt, lo=0.0, lo_open=True, unit="s")
        self.nc = Nu if self.horizon is None else check_int("horizon", self.horizon, 1, Nu, f"in 1..Nu (Nu = {Nu})")
        lo = check_array("lower", self.lower, (n,), finite=False)
        hi = check_array("upper", self.upper, (n,), finite=False)
        if np.isnan(lo).any() or np.isnan(hi).any() or not (lo < hi).all():
            raise ValueError(f"lower < upper expected for every drive, got {lo.tolist()} and {hi.tolist()}")
        self.lo, self.hi = lo, hi
        self.rate_dt = None
        if self.rate is not None:
            rate = np.broadcast_to(np.asarray(self.rate, dtype=float), (n,)).copy()
            if not (np.isfinite(rate).all() and (rate > 0).all()):
                raise ValueError(f"rate: expected finite values > 0 [N/s], got {rate.tolist()}")
            self.rate_dt = rate * self.dt
        if self.soft_weight is not None:
            self.soft_weight = check_real("soft_weight", self.soft_weight, lo=0.0, lo_open=True)
        nc, M = self.nc, Nu * nu
        # Move j's force: absolute u_j (block j), incremental u + dt Σ_{i<=j} ũ_i (blocks 0..j).
        j, col = np.arange(nc)[:, None], np.arange(Nu)[None, :]
        on = (col <= j) if self.incremental else (col == j)
        unit = np.eye(nu) * (self.dt if self.incremental else 1.0)
        self._S = (on[:, None, :, None] * unit[None, :, None, :]).reshape(nc, nu, M)
        self.kinds = ("upper", "lower") + (("rate up", "rate down") if self.rate_dt is not None else ())
        self.rows_per_move = len(self.kinds) * n
        # Each lower row is minus its upper row (and rate down minus rate up): the rows are kept
        # as pairs, ``lo <= B U <= hi`` with B = C[plus], hi = d[plus], lo = −d[minus]; pair p of
        # move j is (j, box or rate, drive). Per pair: its bounds at zero force and offset.
        kinds = len(self.kinds)
        rows = np.arange(nc * kinds * n).reshape(nc, kinds // 2, 2, n)
        self.pairs = (rows[:, :, 0].reshape(-1), rows[:, :, 1].reshape(-1))
        hi_c, lo_c = np.empty((nc, kinds // 2, n)), np.empty((nc, kinds // 2, n))
        hi_c[:, 0], lo_c[:, 0] = hi - MARGIN, lo + MARGIN
        if self.rate_dt is not None:
            hi_c[:, 1], lo_c[:, 1] = self.rate_dt - MARGIN, -(self.rate_dt - MARGIN)
        self._hi_c, self._lo_c = hi_c.reshape(-1), lo_c.reshape(-1)
        self._shift = np.zeros((nc, kinds // 2, n))
        self._B_identity: Array | None = None
        self._C_identity: Array | None = None
        self._qp = ActiveSetQP()
        if self.soft_weight is None:  # the DAQP workspace of this size, before the loop runs
            self._qp.prepare(self.pairs[0].size, M)
        self.reset()

    @property
    def n_rows(self) -> int:
        """Number of constraint rows m = Nc · kinds · n_act."""
        return self.nc * self.rows_per_move

    def reset(self) -> None:
        """Forget the warm-start active set."""
        self.active: IntArray = np.zeros(0, np.intp)

    def _rows(self, P: Array | None) -> Array:
        """B = C[plus] for the map P (None = identity, cached): per move, box rows then rate rows."""
        if P is None and self._B_identity is not None:
            return self._B_identity
        K = self._S if P is None else np.einsum("ab,jbm->jam", P, self._S)
        if K.shape[1] != self.n_act:
            raise DimensionError(f"P: expected ({self.n_act}, {self.nu}), got shape giving {K.shape[1]} drives")
        blocks = [K]
        if self.rate_dt is not None:
            dK = K.copy()
            dK[1:] -= K[:-1]
            blocks.append(dK)
        B = np.ascontiguousarray(np.stack(blocks, axis=1).reshape(self.pairs[0].size, -1))
        if P is None:
            self._B_identity = B
        return B

    def bounds(
        self, P: Array | None, offset: Array, u_prev: Array, f_prev: Array | None
    ) -> tuple[Array, Array, Array]:
        """Return the rows of one sample as two-sided bounds ``lo <= B U <= hi`` (see :meth:`build`).

        Returns
        -------
        B : (m/2, Nu·nu) ndarray
            The rows C[plus] (``pairs[0]``), per move j: box rows, then rate rows.
        hi, lo : (m/2,) ndarray
            ``d[plus]`` and ``−d[minus]`` [N] (``±inf``: no bound).
        """
        B = self._rows(P)
        f0 = np.asarray(offset, dtype=float)
        if self.incremental:
            f0 = f0 + (u_prev if P is None else P.dot(u_prev))
        # Box rows: minus the forces at U = 0; rate rows: minus their change (move 0 against
        # f_prev, later moves against the move before; zero for a held offset).
        shift = self._shift
        if f0.ndim == 2:
            f0 = check_array("offset", f0, (self.nc, self.n_act))
            shift[:, 0] = f0
            if self.rate_dt is not None:
                shift[1:, 1] = f0[1:] - f0[:-1]
        else:
            if f0.shape != (self.n_act,):
                f0 = check_array("offset", f0, (self.n_act,))
            shift[:, 0] = f0
        first = f0[0] if f0.ndim == 2 else f0
        rate = self.rate_dt is not None
        if rate and f_prev is not None:
            shift[0, 1] = first - f_prev
        flat = shift.reshape(-1)
        hi, lo = self._hi_c - flat, self._lo_c - flat
        if f0.ndim == 2 and rate:
            shift[1:, 1] = 0.0
        if rate and f_prev is None:  # no previous command: no rate bound for move 0
            n = self.n_act
            hi[n : 2 * n], lo[n : 2 * n] = np.inf, -np.inf
        return B, hi, lo

    def build(self, P: Array | None, offset: Array, u_prev: Array, f_prev: Array | None) -> tuple[Array, Array]:
        """Constraint rows for one sample.

        Parameters
        ----------
        P : (n_act, nu) ndarray or None
            Linear part of the input-to-force map (None: identity).
        offset : (n_act,) or (Nc, n_act) ndarray
            Forces at u = 0 [N] (e.g. F_g(y)), held over the horizon, or one row per move
            (e.g. F_g along a planned path; the rate rows then include its changes).
        u_prev : (nu,) ndarray
            GPC input of the previous sample (incremental variant) [N].
        f_prev : (n_act,) ndarray or None
            Previous drive-force command [N]; None switches the first rate row off.

        Returns
        -------
        C : (m, Nu·nu) ndarray
        d : (m,) ndarray
        """
        return one_sided(*self.bounds(P, offset, u_prev, f_prev), self.pairs, self._matrix(P))

    def _matrix(self, P: Array | None) -> Array | None:
        """Return the one-sided rows C for the identity map (cached), None for another P (formed on use)."""
        if P is not None:
            return None
        if self._C_identity is None:
            B = self._rows(None)
            self._C_identity, _ = one_sided(B, B[:, 0], B[:, 0], self.pairs)
        return self._C_identity

    def describe(self, row: int) -> str:
        """Name a constraint row: ``"drive 2 upper force limit 32 N at move 0"``."""
        move, rest = divmod(int(row), self.rows_per_move)
        kind, drive = divmod(rest, self.n_act)
        name = self.kinds[kind]
        if name.startswith("rate"):
            assert self.rate_dt is not None
            what = f"force-rate limit {self.rate_dt[drive] / self.dt:g} N/s ({name.split()[1]})"
        else:
            bound = self.hi[drive] if name == "upper" else self.lo[drive]
            what = f"{name} force limit {bound:g} N"
        return f"drive {drive + 1} {what} at move {move}"

    def solve(
        self, solver: SquareRootSolver, u_star: Array, cost: float, model: Any, y: Array,
        u_prev: Array, f_prev: Array | None,
    ) -> tuple[Array, float, QPInfo, tuple[Array | None, Array]]:
        """Constrained solve of one sample from the factor in `solver`, warm-started.

        Parameters
        ----------
        solver : SquareRootSolver
            After its solve of this sample (holds R1).
        u_star : (M,) ndarray
            That solve's unconstrained U.
        cost : float
            Its cost.
        model : ControllerModel
            For the input-to-force map at pose `y` (:func:`actuator_map`).
        y : (ny,) ndarray
            Current pose estimate.
        u_prev : (nu,) ndarray
            GPC input of the previous sample.
        f_prev : (n_act,) ndarray or None
            Previous force command (None: no rate row for move 0).

        Returns
        -------
        U, cost, info
            As :func:`~gpcbench.control.qp.solve_factored`; the previous sample's active set,
            shifted one move earlier, is the initial guess.
        (P, f0)
            The map of :func:`actuator_map` at `y` (the command is ``P u + f0``).

        Raises
        ------
        ValueError
            When an input has zero weight (R1 may be singular; Qu > 0 is needed).
        """
        if solver.qu_min <= 0.0:
            raise ValueError("constrained GPC needs input_weight > 0 on every input")
        P, offset = actuator_map(model, np.array(y, dtype=float), self.nu)
        B, hi, lo = self.bounds(P, offset, u_prev, f_prev)
        y0 = B.dot(u_star)
        # u* feasible: it is the solution (count_nonzero: a fraction of the cost of .any() here)
        if not (np.count_nonzero(y0 > hi) or np.count_nonzero(y0 < lo)):
            self.active = _NO_ROWS
            return u_star, cost, QPInfo(_NO_ROWS, _NO_VALUES, 0, "optimal"), (P, offset)
        warm = self.active - self.rows_per_move
        warm = warm[warm >= 0]
        if self.soft_weight is None:
            U, z, info = self._qp.solve_pairs(solver.factor(), u_star, B, hi, lo, y0, self.pairs, warm,
                                              self._matrix(P))
            cost += float(z.dot(z))
        else:
            C, d = one_sided(B, hi, lo, self.pairs, self._matrix(P))
            U, cost, info = solve_factored(self._qp, solver, u_star, cost, C, d, warm, self.soft_weight)
        self.active = info.active
        return U, cost, info, (P, offset)


def actuator_map(model: Any, y: Array, nu: int) -> tuple[Array | None, Array]:
    """Affine input-to-force map ``F = P u + f0`` of ``model.to_actuator`` at pose y.

    Uses ``model.actuator_map(y)`` when the model has it (``RobotModel``: no probing);
    otherwise probes ``to_actuator`` at u = 0 and the unit vectors (it must be affine in u).
    Returns ``(P, f0)`` with P = None meaning the identity.
    """
    direct = getattr(model, "actuator_map", None)
    if callable(direct):
        P, f0 = direct(y)
        return P, np.asarray(f0, dtype=float)
    f0 = np.asarray(model.to_actuator(np.zeros(nu), y.copy()), dtype=float)
    cols = [np.asarray(model.to_actuator(e, y.copy()), dtype=float) - f0 for e in np.eye(nu)]
    P = np.column_stack(cols)
    if P.shape == (nu, nu) and np.array_equal(P, np.eye(nu)):
        return None, f0
    return P, f0
