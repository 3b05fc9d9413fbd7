"""The simulated "real robot": drives, friction, encoders and the integrator.

:class:`Plant` advances a :class:`~gpcbench.robot.SlidingStar` (its own, which
the caller may build with mismatched masses or geometry) by one sample ``dt``
under a zero-order hold on the four drive-force commands::

    M(y) y'' + c(y, y') + G(y) = J^T (F + F_fric(J y')) + Q_ext

The commands are clipped to the drive limit and optionally pass a first-order
current loop ``tau F' = sat(F_cmd) - F``. Friction and the encoders exist only
here, never in the controller's model (plant.md §3.2, §9.4-9.6). The drive
parameters and the friction law are in :mod:`gpcbench.drives` (re-exported here),
the integrator is :func:`gpcbench.integrate.rk4`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gpcbench._validate import check_array, check_choice, check_int, check_real
from gpcbench.drives import (
    DriveParameters,
    EncoderParameters,
    FrictionParameters,
    friction_force,
    friction_law,
    lag_stage_weights,
)
from gpcbench.errors import SimulationError
from gpcbench.integrate import rk4
from gpcbench.robot import SlidingStar

__all__ = [
    "DriveParameters",
    "EncoderParameters",
    "FrictionParameters",
    "Plant",
    "StepInfo",
    "friction_force",
]

Array = NDArray[np.float64]
Forces = list[float]

_INTEGRATORS = ("rk4", "solve_ivp")
#: h x (fastest friction mode) per RK4 step; RK4 is stable up to 2.78 on the negative real axis.
_RK4_FRICTION_STEP = 2.5
#: Refuse friction laws that would need more RK4 steps per sample than this.
_MAX_SUBSTEPS = 10_000


@dataclass(frozen=True, eq=False)
class StepInfo:
    """What one :meth:`Plant.step` applied.

    Attributes
    ----------
    applied : (4,) ndarray
        Drive force averaged over the step [N]: the saturated command without a
        current lag, its exact first-order-lag mean with one.
    saturated : (4,) ndarray of bool
        True where |command| exceeded ``DriveParameters.max_force``.
    """

    applied: Array
    saturated: NDArray[np.bool_]


class Plant:
    """The simulated Sliding Star: integrates the true dynamics one sample at a time.

    Parameters
    ----------
    robot : SlidingStar
        The true robot (may differ from the controller's nominal model).
    dt : float > 0
        Sample time; the command is held constant over it [s].
    friction : FrictionParameters, optional
        Drive friction; default none.
    encoders : EncoderParameters, optional
        Drive measurement; default 2000 counts/rev, no offsets, no noise.
    drives : DriveParameters, optional
        Force limit and current lag; default 160 N, no lag.
    external_force : (3,) array_like
        Constant generalized load on the platform [Fx N, Fz N, M_psi N m].
    integrator : {"rk4", "solve_ivp"}
        Fixed-step RK4 with ``substeps`` steps per sample, or scipy's DOP853
        (rtol 1e-10, atol 1e-12) over each sample as the slow reference.
    substeps : int >= 1
        RK4 steps per sample.
    seed : int or None
        Seed of the encoder-noise generator ``np.random.default_rng(seed)``;
        :meth:`reset` re-seeds it, so every run from a reset is reproducible.
    resolve_friction : bool
        Raise the RK4 step count above ``substeps`` when the friction law is
        too stiff for the step (see Notes); :attr:`rk4_substeps` is the count
        used. False keeps exactly ``substeps``.

    Notes
    -----
    The state is [y, y'] (6) or, with a current lag tau > 0, [y, y', F] (10).
    The lag is linear with a held input, so the RK4 path uses its exact
    solution F(s) = u + (F0 - u) exp(-s/tau) instead of integrating it (RK4
    on F would be unstable for tau < h/2.8, h = dt/substeps), and picks the
    stage forces so that RK4's velocity and position quadratures of F are
    exact over each step (:func:`~gpcbench.drives.lag_stage_weights`): sampling F at the stage
    times would make the impulse of every command change wrong by ~0.5 % when
    tau ~ h. ``solve_ivp`` integrates the 10-state :meth:`derivative` directly.

    Friction with a small smoothing velocity is stiff near v = 0: it acts as
    a damper of slope k = max(F_c, F_s)/v_eps + b_v per drive, whose fastest
    mode is at most k/m_d (M >= m_d J^T J). RK4 is stable only for
    h k/m_d < 2.78 (h < 0.6 ms for F_c = 3 N, v_eps = 1e-4 m/s); at h = 2 ms
    the velocity chatters inside the friction band and the pose drifts by
    ~0.1 mm from the reference integrator within 2 s. With
    ``resolve_friction`` the plant therefore uses
    ``max(substeps, ceil(dt k / (2.5 m_d)))`` RK4 steps (37 for that example,
    ~3e-9 m from ``solve_ivp``); zero or soft friction costs nothing extra.
    """

    def __init__(
        self,
        robot: SlidingStar,
        dt: float,
        *,
        friction: FrictionParameters | None = None,
        encoders: EncoderParameters | None = None,
        drives: DriveParameters | None = None,
        external_force: Sequence[float] | Array = (0.0, 0.0, 0.0),
        integrator: str = "rk4",
        substeps: int = 10,
        seed: int | None = 0,
        resolve_friction: bool = True,
    ) -> None:
        if not isinstance(robot, SlidingStar):
            raise ValueError(f"robot must be a SlidingStar, got {type(robot).__name__}")
        check_real("dt", dt, lo=0.0, lo_open=True, unit="s")
        friction = FrictionParameters() if friction is None else friction
        encoders = EncoderParameters() if encoders is None else encoders
        drives = DriveParameters() if drives is None else drives
        for name, value, cls in (
            ("friction", friction, FrictionParameters),
            ("encoders", encoders, EncoderParameters),
            ("drives", drives, DriveParameters),
        ):
            if not isinstance(value, cls):
                raise ValueError(f"{name} must be a {cls.__name__}, got {type(value).__name__}")
        check_choice("integrator", integrator, _INTEGRATORS)
        check_int("substeps", substeps, 1)
        if seed is not None:
            check_int("seed", seed, 0, rule=">= 0 (or None)")

        self.robot = robot
        self.dt = float(dt)
        self.friction = friction
        self.encoders = encoders
        self.drives = drives
        self.integrator = integrator
        self.substeps = int(substeps)
        self.seed = seed
        self.external_force = external_force  # validated by the setter

        self._friction = friction_law(friction)
        self._lag = float(drives.current_lag)
        self._max_force = float(drives.max_force)
        self._offsets = np.asarray(encoders.zero_offsets, dtype=float)
        p = robot.params
        self._resolution = p.screw_lead / (p.gear_ratio * encoders.counts_per_rev)
        self._noise = float(encoders.noise)
        self.rk4_substeps = self.substeps
        if resolve_friction and integrator == "rk4" and not friction.is_zero:
            # Steepest slope of the friction law [N s/m] and a bound on its fastest mode [1/s].
            slope = max(friction.coulomb, friction.stiction) / friction.smoothing_velocity
            rate = (slope + friction.viscous) / p.drive_mass
            needed = math.ceil(self.dt * rate / _RK4_FRICTION_STEP)
            if needed > _MAX_SUBSTEPS:
                raise ValueError(
                    f"friction.smoothing_velocity ({friction.smoothing_velocity} m/s) is so small "
                    f"that RK4 would need {needed} steps per sample (limit {_MAX_SUBSTEPS}); "
                    "use a larger smoothing_velocity or resolve_friction=False"
                )
            self.rk4_substeps = max(self.substeps, needed)
        if self._lag > 0:
            h = self.dt / self.rk4_substeps
            self._lag_stage = lag_stage_weights(h / self._lag)
            self._decay_step = math.exp(-self.dt / self._lag)  # over one sample
        self.reset(np.zeros(3))

    # ------------------------------------------------------------------ state
    def reset(
        self,
        y0: Any,
        ydot0: Any | None = None,
        *,
        drive_force: Any | None = None,
    ) -> None:
        """Restart at time 0 from a pose and velocity, and re-seed the encoder noise.

        Parameters
        ----------
        y0 : (3,) array_like
            Initial pose [m, m, rad].
        ydot0 : (3,) array_like, optional
            Initial velocity [m/s, m/s, rad/s]; default at rest.
        drive_force : (4,) array_like, optional
            Initial applied drive force [N] (the current-loop state when
            ``current_lag > 0``); default zero.
        """
        pose = check_array("y0", y0, (3,))
        vel = np.zeros(3) if ydot0 is None else check_array("ydot0", ydot0, (3,))
        force = np.zeros(4) if drive_force is None else check_array("drive_force", drive_force, (4,))
        self._state: list[float] = [*pose.tolist(), *vel.tolist()]
        self._force: Forces = force.tolist()
        self._steps = 0
        self._rng = np.random.default_rng(self.seed)

    @property
    def y(self) -> Array:
        """Platform pose [x, z, psi] [m, m, rad], shape (3,) (a copy)."""
        return np.array(self._state[:3])

    @property
    def ydot(self) -> Array:
        """Platform velocity [m/s, m/s, rad/s], shape (3,) (a copy)."""
        return np.array(self._state[3:])

    @property
    def t(self) -> float:
        """Time since the last reset [s] (steps x dt, no accumulated rounding)."""
        return self._steps * self.dt

    @property
    def drive_force(self) -> Array:
        """Drive force applied now, after saturation and current lag [N], shape (4,)."""
        return np.array(self._force)

    @property
    def resolution(self) -> float:
        """Encoder resolution at the carriage, screw_lead / (gear_ratio counts_per_rev) [m]."""
        return self._resolution

    @property
    def external_force(self) -> Array:
        """Constant generalized load [Fx N, Fz N, M_psi N m], shape (3,); settable between steps."""
        return np.array(self._external)

    @external_force.setter
    def external_force(self, value: Sequence[float] | Array) -> None:
        ex, ez, em = check_array("external_force", value, (3,)).tolist()
        self._external = (ex, ez, em)

    # ------------------------------------------------------------------ dynamics
    def derivative(self, state: Any, force: Any) -> Array:
        """Right-hand side of the plant ODE, as used by the integrators.

        Parameters
        ----------
        state : (6,) or (10,) array_like
            [y, y'] without a current lag, [y, y', F] with one [m, rad, m/s, rad/s, N].
        force : (4,) array_like
            Held, already saturated drive-force input [N]: the applied force
            without a lag, the current-loop set point with one.

        Returns
        -------
        dstate : ndarray
            Time derivative of ``state``, same shape.
        """
        n = 10 if self._lag > 0 else 6
        s = check_array("state", state, (n,)).tolist()
        u = check_array("force", force, (4,)).tolist()
        applied = s[6:] if self._lag > 0 else u
        x, z, psi, xd, zd, psid = s[:6]
        acc = self.robot.accelerations(
            x, z, psi, xd, zd, psid, applied, self._external, self._friction
        )
        out = np.empty(n)
        out[:3] = s[3:6]
        out[3:6] = acc
        if self._lag > 0:
            out[6:] = (np.array(u) - np.array(applied)) / self._lag
        return out

    def friction_force(self, drive_velocity: Any) -> Array:
        """Friction of each drive at carriage velocities q' [m/s] -> [N], shape (4,)."""
        return friction_force(check_array("drive_velocity", drive_velocity, (4,)), self.friction)

    def step(self, drive_force_cmd: Any) -> StepInfo:
        """Advance by one sample ``dt`` with the command held constant (zero-order hold).

        Parameters
        ----------
        drive_force_cmd : (4,) array_like
            Commanded drive forces [N]; clipped to +-``max_force``.

        Returns
        -------
        StepInfo
            The mean applied force and the saturation flags.

        Raises
        ------
        SimulationError
            If the state stops being finite (the robot diverged) or ``solve_ivp`` fails.
        """
        cmd = check_array("drive_force_cmd", drive_force_cmd, (4,))
        saturated = np.abs(cmd) > self._max_force
        u = np.clip(cmd, -self._max_force, self._max_force)
        f0 = np.array(self._force)
        try:
            if self.integrator == "rk4":
                self._rk4(u.tolist())
            else:
                self._solve_ivp(u)
        except (OverflowError, ValueError) as exc:
            # A diverging state reaches math.tan(inf) or overflows inside the kernel.
            raise SimulationError(
                f"plant integration failed at t = {self.t:.4f} s from state {self._state}: {exc}"
            ) from exc
        if self._lag > 0:
            # Exact mean of u + (F0 - u) exp(-t/tau) over [0, dt].
            mean = u + (f0 - u) * (self._lag / self.dt) * (1.0 - self._decay_step)
        else:
            mean = u
            self._force = u.tolist()
        if not all(map(math.isfinite, self._state)):
            raise SimulationError(
                f"plant state became non-finite at t = {self.t + self.dt:.4f} s: {self._state}"
            )
        self._steps += 1
        return StepInfo(applied=mean, saturated=saturated)

    def _rk4(self, u: Forces) -> None:
        """One sample by :func:`~gpcbench.integrate.rk4` in plain floats."""
        accelerations = self.robot.accelerations
        external, friction = self._external, self._friction

        def f(s: list[float], force: Forces) -> list[float]:
            x, z, p, xd, zd, pd = s
            return [xd, zd, pd, *accelerations(x, z, p, xd, zd, pd, force, external, friction)]

        n = self.rk4_substeps
        if self._lag > 0:
            # Stage forces u + (F - u) w that integrate the exact lag response (see Notes).
            w_a, w_b, w_c = self._lag_stage
            inputs = []
            end = self._force
            for _ in range(n):
                d = [fi - ui for ui, fi in zip(u, end, strict=True)]
                start = [ui + di * w_a for ui, di in zip(u, d, strict=True)]
                mid = [ui + di * w_b for ui, di in zip(u, d, strict=True)]
                end = [ui + di * w_c for ui, di in zip(u, d, strict=True)]
                inputs.append((start, mid, end))
            self._state = rk4(f, self._state, self.dt / n, inputs)
            self._force = end
        else:
            self._state = rk4(f, self._state, self.dt / n, [(u, u, u)] * n)

    def _solve_ivp(self, u: Array) -> None:
        """Integrate one sample with DOP853 (rtol 1e-10, atol 1e-12), the reference path."""
        from scipy.integrate import solve_ivp  # the slow reference path only: import on use

        s0 = np.array(self._state + self._force) if self._lag > 0 else np.array(self._state)
        sol = solve_ivp(
            lambda _t, s: self.derivative(s, u),
            (0.0, self.dt),
            s0,
            method="DOP853",
            rtol=1e-10,
            atol=1e-12,
        )
        if not sol.success:
            raise SimulationError(f"solve_ivp failed at t = {self.t:.4f} s: {sol.message}")
        s = sol.y[:, -1].tolist()
        self._state = s[:6]
        if self._lag > 0:
            self._force = s[6:]

    # ------------------------------------------------------------------ sensors
    def true_drive_positions(self) -> Array:
        """Exact drive positions IK(y) [m], shape (4,): no offsets, noise or quantization."""
        return self.robot.inverse_kinematics(self.y)

    def true_drive_velocities(self) -> Array:
        """Exact carriage velocities q' = J(y) y' [m/s], shape (4,)."""
        return self.robot.drive_velocity(self.y, self.ydot)

    def measure(self) -> Array:
        """Read the encoders: the 4 drive positions [m], shape (4,).

        Returns round((IK(y) + zero_offsets + noise) / resolution) x resolution:
        an integer number of counts; the noise is Gaussian with std ``noise``
        counts, drawn from the plant's seeded generator.
        """
        q = self.true_drive_positions() + self._offsets
        if self._noise > 0:
            q += (self._noise * self._resolution) * self._rng.standard_normal(4)
        counts: Array = np.round(q / self._resolution) * self._resolution
        return counts
