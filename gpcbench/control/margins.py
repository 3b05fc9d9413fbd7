"""Stability margins of a sampled feedback loop, broken at the plant inputs (python-control).

The loop is a discrete plant P (inputs: the drive forces, outputs: what the controller
measures) and a discrete controller K (inputs: the measurements, outputs: the drive-force
commands), connected as ``u = K y``, ``y = P u`` — the controller carries its own sign. Broken at
the plant inputs, the loop transfer with the negative-feedback convention is ``L = -K P``
(m × m for m inputs), and the closed loop is stable when every pole of
``P (I - K P)^-1`` lies inside the unit circle.

:func:`loop_margins` reports what an engineer asks of such a loop:

- the closed loop's spectral radius (< 1: stable);
- the classical gain and phase margins loop at a time (one input broken, the others closed),
  the smallest over the inputs;
- the balanced disk margin of all inputs at once (simultaneous gain and phase variations on
  every input, ``control.disk_margins``; MIMO needs slycot);
- the delay margin: the smallest delay common to all inputs that makes the loop unstable, in
  seconds, from the eigenvalues of ``L(e^{jωT})`` crossing the unit circle.

Nothing here knows about robots or configs: matrices in, numbers out.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_int, check_real
from gpcbench.errors import DimensionError

__all__ = ["InputMargins", "LoopMargins", "LoopResponse", "loop_margins", "loop_response"]

Array = NDArray[np.float64]
#: A discrete state-space system as (A, B, C, D) arrays.
StateSpaceArrays = tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike]


@dataclass(frozen=True)
class InputMargins:
    """Margins of the loop broken at one plant input, the other inputs closed.

    Attributes
    ----------
    gain_margin_dB : float
        Gain increase [dB] that brings the loop to instability (inf if the phase never crosses
        -180°; negative for a loop that a gain decrease destabilizes).
    phase_margin_deg : float
        Phase lag [deg] at the gain crossover that brings it to instability (inf: no crossover).
    delay_margin_s : float
        phase margin / crossover frequency [s] (inf: no crossover).
    """

    gain_margin_dB: float
    phase_margin_deg: float
    delay_margin_s: float


@dataclass(frozen=True)
class LoopMargins:
    """Stability margins of a sampled loop (see the module docstring).

    Attributes
    ----------
    spectral_radius : float
        Largest closed-loop pole modulus [-]; the loop is stable below 1.
    gain_margin_dB, phase_margin_deg : float
        Smallest loop-at-a-time margins over the inputs [dB, deg].
    disk_margin : float
        Balanced disk margin α of all inputs at once [-] (0: no margin; 2: the largest).
    disk_gain_margin_dB, disk_phase_margin_deg : float
        The gain and phase variations that α guarantees simultaneously on every input.
    delay_margin_s : float
        Smallest common input delay that destabilizes the loop [s] (0 if it is unstable already).
    inputs : tuple of InputMargins
        Loop-at-a-time margins of each input.
    """

    spectral_radius: float
    gain_margin_dB: float
    phase_margin_deg: float
    disk_margin: float
    disk_gain_margin_dB: float
    disk_phase_margin_deg: float
    delay_margin_s: float
    inputs: tuple[InputMargins, ...]

    @property
    def stable(self) -> bool:
        """True if every closed-loop pole lies strictly inside the unit circle."""
        return self.spectral_radius < 1.0


def _system(name: str, arrays: StateSpaceArrays, dt: float) -> Any:
    """Build a python-control discrete StateSpace from (A, B, C, D), shapes checked."""
    A, B, C, D = arrays
    n = np.asarray(A).shape[0] if np.ndim(A) == 2 else 0
    A_arr = check_array(f"{name} A", A, (n, n))
    B_arr = check_array(f"{name} B", B, (n, None))
    C_arr = check_array(f"{name} C", C, (None, n))
    D_arr = check_array(f"{name} D", D, (C_arr.shape[0], B_arr.shape[1]))
    return control.ss(A_arr, B_arr, C_arr, D_arr, dt)


#: Relative tolerance with which a crossing python-control reports must hold when the loop is
#: evaluated there (|L| = 1 at a gain crossover, Im L = 0 at a phase crossover); its brentq
#: refines true crossings to ~1e-12.
CROSSING_TOL = 1e-6


def _decibel(gain: float) -> float:
    if not math.isfinite(gain):
        return math.inf
    return 20.0 * math.log10(gain) if gain > 0 else -math.inf


def _siso_margins(loop: Any) -> InputMargins:
    """Gain, phase and delay margin of one SISO loop transfer (negative-feedback convention)."""
    # A loop with an integrator has its pole on the unit circle at z = 1, where python-control
    # evaluates it while looking for crossings: the division by zero there is expected.
    with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        _, _, _, w_180, w_c, _ = control.stability_margins(loop, returnall=True)
        at_nyquist = complex(np.asarray(loop(-1.0)).reshape(-1)[0])

        def value(w: float) -> complex:
            return complex(np.asarray(loop(np.exp(1j * w * loop.dt))).reshape(-1)[0])

        # python-control finds the crossings of a discrete loop as roots of a polynomial in z; for
        # a high-order loop some are not crossings at all (|L| = 0.73 at a reported "gain
        # crossover" of the paper's incremental loop): keep only those the loop itself confirms.
        gains = [v for v in map(value, np.atleast_1d(w_c)) if abs(abs(v) - 1.0) <= CROSSING_TOL]
        phases = [v for v in map(value, np.atleast_1d(w_180))
                  if v.real < 0 and abs(v.imag) <= CROSSING_TOL * abs(v)]
    wgc_all = [w for w in np.atleast_1d(w_c) if abs(abs(value(w)) - 1.0) <= CROSSING_TOL]
    pms = [float(np.remainder(np.degrees(np.angle(v)), 360.0) - 180.0) for v in gains]
    k = int(np.argmin(np.abs(pms))) if pms else -1
    pm, wgc = (pms[k], float(wgc_all[k])) if pms else (math.inf, math.nan)
    gms = [1.0 / abs(v) if abs(v) > 0 else math.inf for v in phases]
    with np.errstate(divide="ignore"):
        gm = min(gms, key=lambda g: abs(math.log(g)) if math.isfinite(g) else math.inf) if gms else math.inf
    # The phase may cross -180 degrees exactly at the Nyquist frequency (z = -1), where a real
    # loop is real: python-control's crossing search does not always report that point.
    if at_nyquist.real < 0 and abs(at_nyquist.imag) <= 1e-12 * abs(at_nyquist.real):
        gm = min(gm, 1.0 / -at_nyquist.real) if -at_nyquist.real <= 1.0 else gm
    if math.isfinite(pm) and math.isfinite(wgc) and wgc > 0:
        delay = max(math.radians(pm), 0.0) / wgc
    else:
        delay = math.inf
    return InputMargins(gain_margin_dB=_decibel(gm), phase_margin_deg=pm, delay_margin_s=delay)


def _delay_margin(loop: Any, dt: float, omega: Array) -> float:
    """Smallest common input delay [s] at which an eigenvalue of e^{-jωτ} L(e^{jωT}) reaches -1."""
    from scipy.optimize import brentq

    m = loop.ninputs

    def eigenvalues(w: float) -> Array:
        return np.asarray(np.linalg.eigvals(np.asarray(loop(np.exp(1j * w * dt))).reshape(m, m)))

    def log_modulus(w: float, k: int) -> float:
        # the k-th smallest eigenvalue modulus: continuous in w, so its crossings of 1 are roots
        return float(np.log(np.sort(np.abs(eigenvalues(w)))[k]))

    response = np.asarray(loop.frequency_response(omega).complex).reshape(m, m, -1)
    modulus = np.sort(np.abs(np.linalg.eigvals(np.moveaxis(response, -1, 0))), axis=1)
    best = math.inf
    for k in range(m):
        for i in np.flatnonzero(np.diff(np.sign(np.log(modulus[:, k]))) != 0):
            w = brentq(log_modulus, omega[i], omega[i + 1], args=(k,), xtol=1e-12 * omega[i], rtol=1e-14)
            values = eigenvalues(w)
            lam = values[np.argmin(np.abs(np.abs(values) - 1.0))]
            best = min(best, ((math.pi + float(np.angle(lam))) % (2.0 * math.pi)) / w)
    return best


def _disk_margins(loop: Any, omega: Array) -> tuple[float, float, float]:
    """Balanced disk margin (α, gain dB, phase deg) by python-control, on a refined grid.

    For MIMO loops every frequency costs a μ bound (slycot ``ab13md``, ~1 ms): the margins are
    evaluated on every 8th point of `omega`, then on 200 points between the neighbours of the
    worst one, so a narrow resonance is resolved at a quarter of the cost of the whole grid.
    """
    coarse = omega[::8] if omega.size > 64 else omega
    dm, dgm, dpm = (np.asarray(v, dtype=float) for v in control.disk_margins(loop, coarse, skew=0.0, returnall=True))
    i = int(np.argmin(dm))
    lo, hi = coarse[max(i - 1, 0)], coarse[min(i + 1, coarse.size - 1)]
    fine = np.geomspace(lo, hi, 200) if hi > lo else coarse[i:i + 1]
    fdm, fdgm, fdpm = (np.asarray(v, dtype=float) for v in control.disk_margins(loop, fine, skew=0.0, returnall=True))
    return (float(min(dm.min(), fdm.min())), float(min(dgm.min(), fdgm.min())), float(min(dpm.min(), fdpm.min())))


def _loops_at_a_time(loop: Any, dt: float) -> list[Any]:
    """SISO loop transfers ``[L (I + E L)^-1]_ii`` of each input, the other inputs closed."""
    m = loop.ninputs
    if m == 1:
        return [loop]
    out = []
    for i in range(m):
        others = np.eye(m)
        others[i, i] = 0.0
        out.append(control.feedback(loop, control.ss([], [], [], others, dt))[i, i])
    return out


@dataclass(frozen=True)
class LoopResponse:
    """Frequency response of a sampled loop broken at the plant inputs (what a Bode or Nyquist plot draws).

    Attributes
    ----------
    omega : (n,) ndarray
        Frequencies [rad/s], in (0, π/T).
    loop_at_a_time : (m, n) ndarray of complex
        ``[L (I + E L)^-1]_ii(e^{jωT})`` of each input i, the other inputs closed (the loops whose
        margins are :attr:`LoopMargins.inputs`).
    eigenvalues : (n, m) ndarray of complex
        Eigenvalues of ``L(e^{jωT})`` at each frequency (the characteristic loci; the delay margin is
        where one crosses the unit circle), sorted by modulus.
    """

    omega: Array
    loop_at_a_time: NDArray[np.complex128]
    eigenvalues: NDArray[np.complex128]


def loop_response(plant: StateSpaceArrays, controller: StateSpaceArrays, dt: float, n: int = 600,
                  lowest: float = 1e-4) -> LoopResponse:
    """Frequency response of the loop ``L = -K P`` broken at the plant inputs (see :func:`loop_margins`).

    Parameters
    ----------
    plant, controller : (A, B, C, D) of array_like
        As for :func:`loop_margins`.
    dt : float > 0
        Sample time T [s].
    n : int >= 2
        Number of log-spaced frequencies, from ``lowest`` π/T to just below π/T.
    lowest : float in (0, 1)
        Lowest frequency as a fraction of the Nyquist frequency π/T.

    Returns
    -------
    LoopResponse

    Examples
    --------
    The sampled integrator of :func:`loop_margins`: the loop's modulus is 1 where its phase
    margin is read.

    >>> T, k = 0.02, 25.0
    >>> r = loop_response(([[1.0]], [[T]], [[1.0]], [[0.0]]), (np.zeros((0, 0)), np.zeros((0, 1)),
    ...                   np.zeros((1, 0)), [[-k]]), T, n=400)
    >>> r.loop_at_a_time.shape, r.eigenvalues.shape
    ((1, 400), (400, 1))
    >>> bool(np.abs(r.loop_at_a_time[0, 0]) > 1 > np.abs(r.loop_at_a_time[0, -1]))
    True
    """
    dt = check_real("dt", dt, lo=0.0, lo_open=True, unit="s")
    n = check_int("n", n, lo=2)
    lowest = check_real("lowest", lowest, lo=0.0, lo_open=True)
    if lowest >= 1.0:
        raise ValueError(f"lowest must be below 1 (a fraction of the Nyquist frequency), got {lowest!r}")
    P = _system("plant", plant, dt)
    K = _system("controller", controller, dt)
    if K.ninputs != P.noutputs or K.noutputs != P.ninputs:
        raise DimensionError(f"controller: expected {P.noutputs} inputs and {P.ninputs} outputs, "
                             f"got {K.ninputs} and {K.noutputs}")
    nyquist = math.pi / dt
    omega = np.logspace(math.log10(lowest * nyquist), math.log10(nyquist * (1.0 - 1e-9)), n)
    loop = -K * P
    m = loop.ninputs
    with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        siso = np.array([np.asarray(b.frequency_response(omega).complex).reshape(-1)
                         for b in _loops_at_a_time(loop, dt)])
        full = np.asarray(loop.frequency_response(omega).complex).reshape(m, m, -1)
        eig = np.linalg.eigvals(np.moveaxis(full, -1, 0))
    order = np.argsort(np.abs(eig), axis=1)
    return LoopResponse(omega=omega, loop_at_a_time=siso.astype(complex),
                        eigenvalues=np.take_along_axis(eig, order, axis=1).astype(complex))


def loop_margins(
    plant: StateSpaceArrays,
    controller: StateSpaceArrays,
    dt: float,
    omega: ArrayLike | None = None,
) -> LoopMargins:
    """Stability margins of the sampled loop ``u = K y``, ``y = P u``, broken at the plant inputs.

    Parameters
    ----------
    plant : (A, B, C, D) of array_like
        Discrete plant P: states n_p, m inputs (the actuator commands), p outputs (the measurements).
    controller : (A, B, C, D) of array_like
        Discrete controller K: p inputs, m outputs, with its own sign (``u = K y``). A static gain
        has empty A (shape (0, 0)), B (0, p) and C (m, 0).
    dt : float > 0
        Sample time T [s] of both.
    omega : (n,) array_like, optional
        Frequencies [rad/s] for the disk and delay margins, within (0, π/T); default 2000
        log-spaced points from 1e-4 π/T to just below π/T.

    Returns
    -------
    LoopMargins

    Raises
    ------
    DimensionError
        (a ``ValueError``) if the matrices do not fit together.

    Notes
    -----
    ``L = -K P`` is the loop transfer at the plant inputs with the negative-feedback convention,
    ``S = (I + L)^-1``. The loop-at-a-time margin of input i is that of ``[L (I + E L)^-1]_ii`` with
    ``E`` the identity without its i-th one (the other loops closed). The delay margin solves
    ``λ(L(e^{jωT})) e^{-jωτ} = -1`` for the smallest τ > 0 over the frequencies where an eigenvalue
    of L has modulus one.

    Examples
    --------
    A sampled integrator under proportional feedback, ``P = T/(z - 1)``, ``u = -k y`` with kT = 0.5:
    the closed-loop pole is ``1 - kT``, the gain margin 2/(kT), the phase margin π/2 - ω_c T/2 with
    ``ω_c T = 2 asin(kT/2)``:

    >>> T, k = 0.02, 25.0
    >>> m = loop_margins(([[1.0]], [[T]], [[1.0]], [[0.0]]), (np.zeros((0, 0)), np.zeros((0, 1)),
    ...                  np.zeros((1, 0)), [[-k]]), T)
    >>> round(m.spectral_radius, 12), round(m.gain_margin_dB, 3), round(m.phase_margin_deg, 2)
    (0.5, 12.041, 75.52)
    >>> round(m.delay_margin_s / T, 3)
    2.608
    """
    dt = check_real("dt", dt, lo=0.0, lo_open=True, unit="s")
    P = _system("plant", plant, dt)
    K = _system("controller", controller, dt)
    m, p = P.ninputs, P.noutputs
    if K.ninputs != p or K.noutputs != m:
        raise DimensionError(
            f"controller: expected {p} inputs and {m} outputs (the plant's outputs and inputs), "
            f"got {K.ninputs} and {K.noutputs}"
        )
    nyquist = math.pi / dt
    if omega is None:
        grid = np.logspace(math.log10(1e-4 * nyquist), math.log10(nyquist * (1.0 - 1e-9)), 2000)
    else:
        grid = check_array("omega", omega, (None,))
        if grid.size < 2 or np.any(grid <= 0) or np.any(grid >= nyquist):
            raise ValueError(f"omega must hold >= 2 frequencies in (0, pi/dt) = (0, {nyquist:.6g}) rad/s")

    closed = control.feedback(P, K, sign=1)
    poles = np.asarray(closed.poles())
    radius = float(np.max(np.abs(poles))) if poles.size else 0.0

    loop = -K * P  # m x m, negative-feedback convention
    per_input = [_siso_margins(broken) for broken in _loops_at_a_time(loop, dt)]

    dm, dgm, dpm = _disk_margins(loop, grid)
    delay = _delay_margin(loop, dt, grid) if radius < 1.0 else 0.0
    return LoopMargins(
        spectral_radius=radius,
        gain_margin_dB=min(x.gain_margin_dB for x in per_input),
        phase_margin_deg=min(x.phase_margin_deg for x in per_input),
        disk_margin=dm,
        disk_gain_margin_dB=dgm,  # python-control gives it in dB already
        disk_phase_margin_deg=dpm,
        delay_margin_s=delay,
        inputs=tuple(per_input),
    )
