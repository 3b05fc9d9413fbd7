"""The simulated "real robot": drives, friction, encoders and the integrator.

:class:`Plant` advances a :class:`~gpcbench.robot.SlidingStar` (its own, which
the caller may build with mismatched masses or geometry) by one sample ``dt``
under a zero-order hold on the four drive-force commands::

    M(y) y'' + c(y, y') + G(y) = J^T (F + F_fric(J y')) + Q_ext

The commands are clipped to the drive limit and optionally pass a first-order
current loop ``tau F' = sat(F_cmd) - F``. Friction and the encoders exist only
here, never in the controller's model (plant.md §3.2, §9.4-9.6).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gpcbench.errors import SimulationError
from gpcbench.robot import SlidingStar, _vector

__all__ = [
    "DriveParameters",
    "EncoderParameters",
    "FrictionParameters",
    "Plant",
    "StepInfo",
    "friction_force",
]

_INTEGRATORS = ("rk4", "solve_ivp")
#: h x (fastest friction mode) per RK4 step; RK4 is stable up to 2.78 on the negative real axis.
_RK4_FRICTION_STEP = 2.5
#: Refuse friction laws that would need more RK4 steps per sample than this.
_MAX_SUBSTEPS = 10_000


def _check_real(owner: str, name: str, value: object, *, positive: bool = False) -> float:
    """Return ``value`` as a float, or raise ValueError naming ``owner.name``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{owner}.{name} must be a real number, got {value!r}")
    if math.isnan(value):
        raise ValueError(f"{owner}.{name} must not be NaN")
    if positive and not value > 0:
        raise ValueError(f"{owner}.{name} must be > 0, got {value!r}")
    if value < 0:
        raise ValueError(f"{owner}.{name} must be >= 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class FrictionParameters:
    """Friction of each drive, acting on its carriage velocity v = q'_i (plant only).

    Attributes
    ----------
    coulomb : float >= 0
        F_c, Coulomb friction force [N].
    viscous : float >= 0
        b_v, viscous friction coefficient [N s/m].
    stiction : float >= 0
        F_s, breakaway force [N]; 0 disables it, otherwise it must be >= ``coulomb``.
    stribeck_velocity : float > 0
        v_s, velocity scale over which stiction decays to Coulomb friction [m/s].
    smoothing_velocity : float > 0
        v_eps, width of the smooth sign tanh(v / v_eps) [m/s].

    Notes
    -----
    F_fric(v) = -(F_c + (F_s - F_c) exp(-(v/v_s)^2)) tanh(v/v_eps) - b_v v.

    The smooth sign has slope F_s/v_eps (or F_c/v_eps) at v = 0, which behaves
    like a stiff viscous damper: a fixed-step integrator must resolve it (see
    :class:`Plant`). It also cannot hold a load without creep: a net force
    F < F_s lets the carriage creep at about v_eps atanh(F/F_s).
    """

    coulomb: float = 0.0
    viscous: float = 0.0
    stiction: float = 0.0
    stribeck_velocity: float = 1e-3
    smoothing_velocity: float = 1e-4

    def __post_init__(self) -> None:
        owner = "FrictionParameters"
        fc = _check_real(owner, "coulomb", self.coulomb)
        _check_real(owner, "viscous", self.viscous)
        fs = _check_real(owner, "stiction", self.stiction)
        _check_real(owner, "stribeck_velocity", self.stribeck_velocity, positive=True)
        _check_real(owner, "smoothing_velocity", self.smoothing_velocity, positive=True)
        if 0 < fs < fc:
            raise ValueError(f"{owner}.stiction ({fs}) must be 0 or >= {owner}.coulomb ({fc})")
        for name in ("coulomb", "viscous", "stiction"):
            if math.isinf(getattr(self, name)):
                raise ValueError(f"{owner}.{name} must be finite")

    @property
    def is_zero(self) -> bool:
        """True when every friction force is zero."""
        return self.coulomb == 0 and self.viscous == 0 and self.stiction == 0


def friction_force(velocity: np.ndarray, params: FrictionParameters) -> np.ndarray:
    """Friction force of each drive for its carriage velocity (vectorized).

    Parameters
    ----------
    velocity : array_like
        Carriage velocities q' [m/s], any shape.
    params : FrictionParameters
        Friction law.

    Returns
    -------
    force : ndarray
        Friction forces [N], same shape; opposes the velocity (F v <= 0).
    """
    v = np.asarray(velocity, dtype=float)
    peak: float | np.ndarray = params.coulomb
    if params.stiction > 0:
        peak = params.coulomb + (params.stiction - params.coulomb) * np.exp(
            -((v / params.stribeck_velocity) ** 2)
        )
    return -peak * np.tanh(v / params.smoothing_velocity) - params.viscous * v


def _friction_law(
    params: FrictionParameters,
) -> Callable[[float, float, float, float], tuple[float, float, float, float]] | None:
    """Scalar law (v1..v4) -> (F1..F4) for the integrator's inner loop, or None when zero."""
    if params.is_zero:
        return None
    fc = float(params.coulomb)
    bv = float(params.viscous)
    inv_eps = 1.0 / float(params.smoothing_velocity)
    tanh = math.tanh
    if params.stiction == 0 and fc == 0.0:
        # Viscous only: -0 * tanh(.) - bv v is exactly (-bv) v, without the tanh calls.
        nbv = -bv

        def viscous(v1: float, v2: float, v3: float, v4: float) -> tuple[float, float, float, float]:
            return nbv * v1, nbv * v2, nbv * v3, nbv * v4

        return viscous
    if params.stiction == 0:

        def law(v1: float, v2: float, v3: float, v4: float) -> tuple[float, float, float, float]:
            return (
                -fc * tanh(v1 * inv_eps) - bv * v1,
                -fc * tanh(v2 * inv_eps) - bv * v2,
                -fc * tanh(v3 * inv_eps) - bv * v3,
                -fc * tanh(v4 * inv_eps) - bv * v4,
            )

        return law
    ds = float(params.stiction) - fc
    inv_vs = 1.0 / float(params.stribeck_velocity)
    exp = math.exp

    def one(v: float) -> float:
        w = v * inv_vs
        return -(fc + ds * exp(-w * w)) * tanh(v * inv_eps) - bv * v

    def law_stribeck(
        v1: float, v2: float, v3: float, v4: float
    ) -> tuple[float, float, float, float]:
        return one(v1), one(v2), one(v3), one(v4)

    return law_stribeck


@dataclass(frozen=True)
class EncoderParameters:
    """Incremental motor encoders, one per drive.

    Attributes
    ----------
    counts_per_rev : int >= 1
        Quadrature counts per motor revolution (500 lines x 4).
    zero_offsets : (4,) tuple of float
        Zero (calibration) error of each drive measurement at the carriage [m].
    noise : float >= 0
        Standard deviation of additive measurement noise [counts].

    Notes
    -----
    The resolution at the carriage is screw_lead / (gear_ratio counts_per_rev)
    [m/count], ≈ 1.67 um with the default robot (see :attr:`Plant.resolution`).
    """

    counts_per_rev: int = 2000
    zero_offsets: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    noise: float = 0.0

    def __post_init__(self) -> None:
        owner = "EncoderParameters"
        cpr = self.counts_per_rev
        if isinstance(cpr, bool) or not isinstance(cpr, int | np.integer) or cpr < 1:
            raise ValueError(f"{owner}.counts_per_rev must be an int >= 1, got {cpr!r}")
        offsets = np.asarray(self.zero_offsets, dtype=float)
        if offsets.shape != (4,) or not np.all(np.isfinite(offsets)):
            raise ValueError(
                f"{owner}.zero_offsets must be 4 finite numbers [m], got {self.zero_offsets!r}"
            )
        noise = _check_real(owner, "noise", self.noise)
        if math.isinf(noise):
            raise ValueError(f"{owner}.noise must be finite")


@dataclass(frozen=True)
class DriveParameters:
    """Power stage of each drive, in drive-force units.

    Attributes
    ----------
    max_force : float > 0
        Saturation of each drive force [N] (peak motor torque x eta i 2 pi / h;
        ≈ 160 N with plant.md §2.3). ``inf`` disables it.
    current_lag : float >= 0
        Time constant tau of a first-order current loop [s]; 0 = ideal force source.
    """

    max_force: float = 160.0
    current_lag: float = 0.0

    def __post_init__(self) -> None:
        _check_real("DriveParameters", "max_force", self.max_force, positive=True)
        lag = _check_real("DriveParameters", "current_lag", self.current_lag)
        if math.isinf(lag):
            raise ValueError("DriveParameters.current_lag must be finite")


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

    applied: np.ndarray
    saturated: np.ndarray


def _lag_stage_weights(ratio: float) -> tuple[float, float, float]:
    """RK4 stage weights (w_a, w_b, w_c) for a force u + (F0 - u) exp(-s/tau) over one step.

    With ``ratio`` = h/tau, stage 1 uses u + (F0 - u) w_a, stages 2 and 3 use
    w_b and stage 4 uses w_c = exp(-h/tau), the exact force at the step's end.
    w_a and w_b make RK4's quadratures exact for this force: its impulse
    (1/6)(w_a + 4 w_b + w_c) = phi1 and its position moment (1/6)(w_a + 2 w_b) = phi2,
    with phi1 = (1 - e^-r)/r and phi2 = (r - 1 + e^-r)/r^2. For h << tau they
    tend to the classical samples 1, exp(-h/2tau), exp(-h/tau) (to O(h^3)).
    """
    r = ratio
    if r < 0.1:
        # Series avoids the cancellation in phi1, phi2 for small r.
        phi1 = phi2 = 0.0
        term1, term2 = 1.0, 0.5
        for k in range(1, 12):
            phi1 += term1
            phi2 += term2
            term1 *= -r / (k + 1)
            term2 *= -r / (k + 2)
    else:
        one_minus_e = -math.expm1(-r)
        phi1 = one_minus_e / r
        phi2 = (r - one_minus_e) / (r * r)
    w_c = math.exp(-r)
    w_b = 0.5 * (6.0 * phi1 - w_c - 6.0 * phi2)
    w_a = 6.0 * phi2 - 2.0 * w_b
    return w_a, w_b, w_c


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
    exact over each step (:func:`_lag_stage_weights`): sampling F at the stage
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
        external_force: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        integrator: str = "rk4",
        substeps: int = 10,
        seed: int | None = 0,
        resolve_friction: bool = True,
    ) -> None:
        if not isinstance(robot, SlidingStar):
            raise ValueError(f"robot must be a SlidingStar, got {type(robot).__name__}")
        if isinstance(dt, bool) or not isinstance(dt, int | float) or not (0 < dt < math.inf):
            raise ValueError(f"dt must be a finite float > 0 [s], got {dt!r}")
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
        if integrator not in _INTEGRATORS:
            raise ValueError(f"integrator must be one of {_INTEGRATORS}, got {integrator!r}")
        if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
            raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
        if seed is not None and (
            isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0
        ):
            raise ValueError(f"seed must be None or an int >= 0, got {seed!r}")

        self.robot = robot
        self.dt = float(dt)
        self.friction = friction
        self.encoders = encoders
        self.drives = drives
        self.integrator = integrator
        self.substeps = int(substeps)
        self.seed = seed
        self.external_force = external_force  # validated by the setter

        self._friction = _friction_law(friction)
        self._kernel: Callable[..., tuple[float, float, float]] | None = None
        self._kernel_key: tuple[float, ...] | None = None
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
            self._lag_stage = _lag_stage_weights(h / self._lag)
            self._decay_step = math.exp(-self.dt / self._lag)  # over one sample
        self.reset(np.zeros(3))

    # ------------------------------------------------------------------ state
    def reset(
        self,
        y0: np.ndarray,
        ydot0: np.ndarray | None = None,
        *,
        drive_force: np.ndarray | None = None,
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
        y0 = _vector(y0, 3, "y0")
        ydot0 = np.zeros(3) if ydot0 is None else _vector(ydot0, 3, "ydot0")
        force = np.zeros(4) if drive_force is None else _vector(drive_force, 4, "drive_force")
        self._state = [*y0.tolist(), *ydot0.tolist()]
        self._force = force.tolist()
        self._steps = 0
        self._rng = np.random.default_rng(self.seed)

    @property
    def y(self) -> np.ndarray:
        """Platform pose [x, z, psi] [m, m, rad], shape (3,) (a copy)."""
        return np.array(self._state[:3])

    @property
    def ydot(self) -> np.ndarray:
        """Platform velocity [m/s, m/s, rad/s], shape (3,) (a copy)."""
        return np.array(self._state[3:])

    @property
    def t(self) -> float:
        """Time since the last reset [s] (steps x dt, no accumulated rounding)."""
        return self._steps * self.dt

    @property
    def drive_force(self) -> np.ndarray:
        """Drive force applied now, after saturation and current lag [N], shape (4,)."""
        return np.array(self._force)

    @property
    def resolution(self) -> float:
        """Encoder resolution at the carriage, screw_lead / (gear_ratio counts_per_rev) [m]."""
        return self._resolution

    @property
    def external_force(self) -> np.ndarray:
        """Constant generalized load [Fx N, Fz N, M_psi N m], shape (3,); settable between steps."""
        return np.array(self._external)

    @external_force.setter
    def external_force(self, value: Sequence[float] | np.ndarray) -> None:
        self._external = tuple(_vector(value, 3, "external_force").tolist())

    # ------------------------------------------------------------------ dynamics
    def derivative(self, state: np.ndarray, force: np.ndarray) -> np.ndarray:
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
        s = _vector(state, n, "state").tolist()
        u = _vector(force, 4, "force").tolist()
        applied = s[6:] if self._lag > 0 else u
        x, z, psi, xd, zd, psid = s[:6]
        acc = self.robot._accelerations(
            x, z, psi, xd, zd, psid, applied, self._external, self._friction
        )
        out = np.empty(n)
        out[:3] = s[3:6]
        out[3:6] = acc
        if self._lag > 0:
            out[6:] = (np.array(u) - np.array(applied)) / self._lag
        return out

    def friction_force(self, drive_velocity: np.ndarray) -> np.ndarray:
        """Friction of each drive at carriage velocities q' [m/s] -> [N], shape (4,)."""
        return friction_force(_vector(drive_velocity, 4, "drive_velocity"), self.friction)

    def step(self, drive_force_cmd: np.ndarray) -> StepInfo:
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
        cmd = _vector(drive_force_cmd, 4, "drive_force_cmd")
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

    def _rk4(self, u: list[float]) -> None:
        """Classical RK4 over one sample in plain floats (the arrays are too small for numpy)."""
        # The dynamics with load and friction bound once (same arithmetic as _accelerations).
        acc = self._kernel
        if acc is None or self._kernel_key != self._external:
            acc = self._kernel = self.robot._acceleration_kernel(self._external, self._friction)
            self._kernel_key = self._external
        h = self.dt / self.rk4_substeps
        h2 = 0.5 * h
        h6 = h / 6.0
        x, z, p, xd, zd, pd = self._state
        lag = self._lag > 0
        f_a = f_b = f_c = u
        if lag:
            f_c = self._force
            w_a, w_b, w_c = self._lag_stage
        for _ in range(self.rk4_substeps):
            if lag:
                # Stage forces u + (F - u) w that integrate the exact lag response (see Notes).
                d = [fi - ui for ui, fi in zip(u, f_c, strict=True)]
                f_a = [ui + di * w_a for ui, di in zip(u, d, strict=True)]
                f_b = [ui + di * w_b for ui, di in zip(u, d, strict=True)]
                f_c = [ui + di * w_c for ui, di in zip(u, d, strict=True)]
            k1x, k1z, k1p = acc(x, z, p, xd, zd, pd, *f_a)
            xd2, zd2, pd2 = xd + h2 * k1x, zd + h2 * k1z, pd + h2 * k1p
            k2x, k2z, k2p = acc(x + h2 * xd, z + h2 * zd, p + h2 * pd, xd2, zd2, pd2, *f_b)
            xd3, zd3, pd3 = xd + h2 * k2x, zd + h2 * k2z, pd + h2 * k2p
            k3x, k3z, k3p = acc(x + h2 * xd2, z + h2 * zd2, p + h2 * pd2, xd3, zd3, pd3, *f_b)
            xd4, zd4, pd4 = xd + h * k3x, zd + h * k3z, pd + h * k3p
            k4x, k4z, k4p = acc(x + h * xd3, z + h * zd3, p + h * pd3, xd4, zd4, pd4, *f_c)
            x += h6 * (xd + 2.0 * (xd2 + xd3) + xd4)
            z += h6 * (zd + 2.0 * (zd2 + zd3) + zd4)
            p += h6 * (pd + 2.0 * (pd2 + pd3) + pd4)
            xd += h6 * (k1x + 2.0 * (k2x + k3x) + k4x)
            zd += h6 * (k1z + 2.0 * (k2z + k3z) + k4z)
            pd += h6 * (k1p + 2.0 * (k2p + k3p) + k4p)
        self._state = [x, z, p, xd, zd, pd]
        if lag:
            self._force = f_c

    def _solve_ivp(self, u: np.ndarray) -> None:
        """Reference integration of one sample with DOP853 (rtol 1e-10, atol 1e-12)."""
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
    def true_drive_positions(self) -> np.ndarray:
        """Exact drive positions IK(y) [m], shape (4,): no offsets, noise or quantization."""
        return self.robot.inverse_kinematics(self.y)

    def true_drive_velocities(self) -> np.ndarray:
        """Exact carriage velocities q' = J(y) y' [m/s], shape (4,)."""
        return self.robot.drive_velocity(self.y, self.ydot)

    def measure(self) -> np.ndarray:
        """Encoder reading of the 4 drive positions [m], shape (4,).

        Returns round((IK(y) + zero_offsets + noise) / resolution) x resolution:
        an integer number of counts; the noise is Gaussian with std ``noise``
        counts, drawn from the plant's seeded generator.
        """
        q = self.true_drive_positions() + self._offsets
        if self._noise > 0:
            q += (self._noise * self._resolution) * self._rng.standard_normal(4)
        return np.round(q / self._resolution) * self._resolution
