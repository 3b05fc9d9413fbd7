"""The drives of the simulated robot: friction, encoders, power stage and current lag.

Parameter dataclasses (validated on construction), the friction law (vectorized for
analysis, scalar for the integrator) and the RK4 stage weights of the first-order
current lag. Used by :class:`gpcbench.plant.Plant`; they exist only in the plant, never
in the controller's model (plant.md §3.2, §9.5-9.6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_int, check_real
from gpcbench.robot import FrictionLaw

__all__ = [
    "DriveParameters",
    "EncoderParameters",
    "FrictionParameters",
    "friction_force",
    "friction_law",
    "lag_stage_weights",
]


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
    :class:`~gpcbench.plant.Plant`). It also cannot hold a load without creep: a net
    force F < F_s lets the carriage creep at about v_eps atanh(F/F_s).

    Examples
    --------
    >>> FrictionParameters(viscous=-1.0)
    Traceback (most recent call last):
    ...
    ValueError: FrictionParameters.viscous must be a finite number >= 0 [N s/m], got -1.0
    """

    coulomb: float = 0.0
    viscous: float = 0.0
    stiction: float = 0.0
    stribeck_velocity: float = 1e-3
    smoothing_velocity: float = 1e-4

    def __post_init__(self) -> None:
        owner = "FrictionParameters"
        fc = check_real(f"{owner}.coulomb", self.coulomb, lo=0.0, unit="N")
        check_real(f"{owner}.viscous", self.viscous, lo=0.0, unit="N s/m")
        fs = check_real(f"{owner}.stiction", self.stiction, lo=0.0, unit="N")
        for name in ("stribeck_velocity", "smoothing_velocity"):
            check_real(f"{owner}.{name}", getattr(self, name), lo=0.0, lo_open=True, unit="m/s")
        if 0 < fs < fc:
            raise ValueError(f"{owner}.stiction ({fs}) must be 0 or >= {owner}.coulomb ({fc})")

    @property
    def is_zero(self) -> bool:
        """True when every friction force is zero."""
        return self.coulomb == 0 and self.viscous == 0 and self.stiction == 0


def friction_force(velocity: ArrayLike, params: FrictionParameters) -> NDArray[np.float64]:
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

    Examples
    --------
    >>> friction_force([0.1, -0.1], FrictionParameters(viscous=20.0))
    array([-2.,  2.])
    """
    v = np.asarray(velocity, dtype=float)
    peak: float | NDArray[np.float64] = params.coulomb
    if params.stiction > 0:
        peak = params.coulomb + (params.stiction - params.coulomb) * np.exp(
            -((v / params.stribeck_velocity) ** 2)
        )
    force: NDArray[np.float64] = -peak * np.tanh(v / params.smoothing_velocity) - params.viscous * v
    return force


def friction_law(params: FrictionParameters) -> FrictionLaw | None:
    """Scalar law (v1..v4) [m/s] -> (F1..F4) [N] for the integrator's inner loop, or None when zero.

    The same law as :func:`friction_force`, specialised on the parameters that are zero
    (viscous only: no tanh calls; no stiction: no exp calls).
    """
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
        check_int(f"{owner}.counts_per_rev", self.counts_per_rev, 1)
        check_array(f"{owner}.zero_offsets", self.zero_offsets, (4,))
        check_real(f"{owner}.noise", self.noise, lo=0.0, unit="counts")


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
        if self.max_force != math.inf:
            check_real("DriveParameters.max_force", self.max_force, lo=0.0, lo_open=True, unit="N")
        check_real("DriveParameters.current_lag", self.current_lag, lo=0.0, unit="s")


def lag_stage_weights(ratio: float) -> tuple[float, float, float]:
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
