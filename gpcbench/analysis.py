"""Linear analysis of a configured GPC loop at a pose: what ``gpcbench analyze`` prints.

At a pose at rest the loop is linear to first order. Each block is linearized through its own
``step`` — the plant through :meth:`gpcbench.plant.Plant.derivative`, the controller (observer +
GPC, the same objects the run uses) through the observer's ``step`` and ``update``
(:mod:`gpcbench.control.observer`, :mod:`gpcbench.control.estimator`) and :meth:`GPCController.step
<gpcbench.control.gpc.GPCController.step>` — by central differences, so the analysis describes
the code that runs, not a second derivation of it. The plant (drives, current lag, friction,
mismatch) is discretized with a zero-order hold over the sample time; the encoders and the forward
kinematics are taken as exact (their quantization is a noise, not a dynamic). The margins come from
:func:`gpcbench.control.margins.loop_margins`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array
from gpcbench.build import Experiment, Observer, build_experiment
from gpcbench.config import ExperimentConfig
from gpcbench.control.constrained import actuator_map
from gpcbench.control.estimator import DisturbanceObserver, input_of
from gpcbench.control.gpc import GPCController
from gpcbench.control.margins import LoopMargins, loop_margins
from gpcbench.control.observer import TrueStateObserver, observer_report
from gpcbench.errors import ConfigError
from gpcbench.plant import Plant
from gpcbench.policy import GPCPolicy

__all__ = ["LOOP_FORMAT", "LoopAnalysis", "analyze_loop", "hold_at_rest"]

Array = NDArray[np.float64]
#: Central-difference step [SI units of each coordinate: m, rad, m/s, N, ...]. The maps are
#: smooth and nearly linear at rest, so truncation is negligible; the rounding error is about
#: 1e-16 |f| / h, below 1e-9 relative.
FD_STEP = 1e-5
#: Tolerance of the minimal realization (``control.minreal``) of the linearized controller.
MINREAL_TOL = 1e-9


@dataclass(frozen=True)
class LoopAnalysis:
    """The linearized loop of one config at one pose, and its margins.

    Attributes
    ----------
    pose : (3,) ndarray
        Operating pose [x, z, ψ] [m, m, rad], at rest.
    holding_force : (4,) ndarray
        Drive forces that hold the true plant there (minimum norm) [N].
    dt : float
        Sample time [s].
    plant, controller : tuple of 4 ndarrays
        Discrete (A, B, C, D): the plant from drive-force commands [N] to the pose [m, rad], the
        controller from the measured pose to the drive-force commands (``u = K y``).
    margins : LoopMargins
        Stability margins broken at the drive inputs.
    hidden_poles : ndarray of complex
        Controller poles outside its minimal realization (no measurement drives them or no
        command shows them); |z| = 1 for the incremental integrator's internal-force direction.
    observer : dict
        :func:`~gpcbench.control.observer.observer_report` of the observer (its poles and step).
    """

    pose: Array
    holding_force: Array
    dt: float
    plant: tuple[Array, Array, Array, Array]
    controller: tuple[Array, Array, Array, Array]
    margins: LoopMargins
    hidden_poles: NDArray[np.complex128]
    observer: dict[str, Any]

    def metrics(self) -> dict[str, float]:
        """Return the ``stability`` section of metrics.json (units in the keys)."""
        m = self.margins
        return {
            "spectral_radius": m.spectral_radius,
            "gain_margin_dB": m.gain_margin_dB,
            "phase_margin_deg": m.phase_margin_deg,
            "disk_margin": m.disk_margin,
            "delay_margin_ms": 1e3 * m.delay_margin_s,
        }


    def record(self) -> dict[str, Any]:
        """Return the loop as plain JSON data: what a run writes to ``loop.json`` for its report.

        ``dt`` [s], ``pose`` [m, m, rad], ``holding_force`` [N], ``plant`` and ``controller`` as
        ``{"A", "B", "C", "D"}`` nested lists, and ``stability`` (:meth:`metrics`, an infinite margin
        as None), so the report draws the Bode and Nyquist figure without building the experiment.
        """
        def arrays(ss: tuple[Array, Array, Array, Array]) -> dict[str, list[Any]]:
            return {k: np.asarray(v, dtype=float).tolist() for k, v in zip("ABCD", ss, strict=True)}

        return {"format": LOOP_FORMAT, "dt": self.dt, "pose": self.pose.tolist(),
                "holding_force": self.holding_force.tolist(), "plant": arrays(self.plant),
                "controller": arrays(self.controller),
                "stability": {k: (v if np.isfinite(v) else None) for k, v in self.metrics().items()}}


#: ``format`` of :meth:`LoopAnalysis.record`.
LOOP_FORMAT = "gpcbench.loop/1"


def _jacobians(func: Callable[[Array, Array], Array], x0: Array, u0: Array) -> tuple[Array, Array]:
    """Central-difference Jacobians of ``func(x, u)`` with respect to x and u at (x0, u0)."""
    f0 = func(x0, u0)
    jx = np.empty((f0.size, x0.size))
    ju = np.empty((f0.size, u0.size))
    for j in range(x0.size):
        e = np.zeros(x0.size)
        e[j] = FD_STEP
        jx[:, j] = (func(x0 + e, u0) - func(x0 - e, u0)) / (2 * FD_STEP)
    for j in range(u0.size):
        e = np.zeros(u0.size)
        e[j] = FD_STEP
        ju[:, j] = (func(x0, u0 + e) - func(x0, u0 - e)) / (2 * FD_STEP)
    return jx, ju


def _holding(plant: Plant, pose: Array) -> tuple[Array, Array]:
    """Return the plant's state at rest at `pose` and the minimum-norm drive force that holds it there."""
    lag = plant.drives.current_lag > 0

    def state(force: Array) -> Array:
        return np.concatenate([pose, np.zeros(3), force]) if lag else np.concatenate([pose, np.zeros(3)])

    def acceleration(force: Array) -> Array:
        return np.asarray(plant.derivative(state(force), force), dtype=float)[3:6]

    # ÿ is affine in the applied force at rest: solve ÿ(F) = 0 in the least-norm sense.
    a0 = acceleration(np.zeros(4))
    gain = np.column_stack([acceleration(np.eye(4)[i]) - a0 for i in range(4)])
    force = -np.linalg.pinv(gain) @ a0
    return state(force), force


def _plant_model(plant: Plant, pose: Array, dt: float) -> tuple[tuple[Array, Array, Array, Array], Array]:
    """ZOH-discretized linearization of the plant at rest at `pose`: drive commands → pose."""
    s0, force = _holding(plant, pose)
    Ac, Bc = _jacobians(lambda s, f: np.asarray(plant.derivative(s, f), dtype=float), s0, force)
    n, m = Bc.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = Ac, Bc
    E = scipy.linalg.expm(aug * dt)
    C = np.zeros((3, n))
    C[:, :3] = np.eye(3)
    return (E[:n, :n], E[:n, n:], C, np.zeros((3, m))), force


def hold_at_rest(observer: Observer, gpc: GPCController, pose: Array, force: Array) -> Array:
    """Set observer and GPC to their state at rest at `pose` under the holding `force`; return u_prev.

    The incremental variant's integrated input is the input whose command is the holding force;
    the model-based observer's disturbance is what holds the plant where that input does not.
    """
    w = np.tile(pose, (gpc.N, 1))
    u_rest: Array = np.zeros(gpc.nu)
    if gpc.incremental:
        P, f0 = actuator_map(gpc.model, pose, gpc.nu)  # F = P u + f0 (P None: the identity)
        u_rest = np.asarray(force - f0 if P is None else np.linalg.lstsq(P, force - f0, rcond=None)[0], dtype=float)
    observer.reset(pose)
    gpc.reset(u_rest)
    if isinstance(observer, DisturbanceObserver):
        gpc.step(np.concatenate([pose, np.zeros(2 * observer.ny)]), w)  # the model at the pose
        a1, a2, g, d = gpc.linearized()
        observer.reset(pose, disturbance=-(g @ input_of(gpc.model, force, pose) + (0.0 if d is None else d)))
        observer.step(pose)
        observer.update(force)
        gpc.reset(u_rest)
    return u_rest


def _controller_model(
    observer: Observer, gpc: GPCController, pose: Array, force: Array
) -> tuple[Array, Array, Array, Array]:
    """Linearization of observer + GPC at rest at `pose`: measured pose → drive-force commands.

    The controller's state is the observer's whole memory (``prediction``, set back with
    ``restore``) and, for the incremental variant, the GPC's integrated input; one sample is
    ``observer.step`` → ``gpc.step`` → ``observer.update`` with the command, as in the loop.
    """
    if isinstance(observer, TrueStateObserver):
        raise ConfigError("analyze: controller.observer.type true_state has no measured-output controller to "
                          "analyse; use triple_integrator or model")
    w = np.tile(pose, (gpc.N, 1))  # the reference holds the pose
    u_rest = hold_at_rest(observer, gpc, pose, force)
    n_obs = observer.prediction.size
    obs0 = observer.prediction

    def step(state: Array, y: Array) -> Array:
        observer.restore(state[:n_obs])
        x_hat = observer.step(y)
        gpc.reset(state[n_obs:] if gpc.incremental else None)
        out = gpc.step(x_hat, w)
        actuator = np.asarray(out.actuator, dtype=float)
        observer.update(actuator)
        memory = [observer.prediction, gpc.u_prev] if gpc.incremental else [observer.prediction]
        return np.concatenate([*memory, actuator])

    s0 = np.concatenate([obs0] + ([u_rest] if gpc.incremental else []))
    jx, jy = _jacobians(step, s0, pose.copy())
    ns = s0.size
    return jx[:ns], jy[:ns], jx[ns:], jy[ns:]


def analyze_loop(cfg: ExperimentConfig, pose: ArrayLike | None = None, *,
                 experiment: Experiment | None = None) -> LoopAnalysis:
    """Linearize the configured GPC loop at a pose at rest and compute its stability margins.

    Parameters
    ----------
    cfg : ExperimentConfig
        A GPC experiment (the PSD loops are not analysed yet).
    pose : (3,) array_like, optional
        Operating pose [x, z, ψ] [m, m, rad]; default the reference's end pose, where the run
        settles.
    experiment : Experiment, optional
        The numeric objects already built from `cfg` (a finished run's: the analysis sets the
        observer's and the controller's state itself); default: built here.

    Returns
    -------
    LoopAnalysis

    Raises
    ------
    ConfigError
        For a PSD controller or a pose the loop cannot hold.

    Examples
    --------
    >>> import gpcbench
    >>> from gpcbench.analysis import analyze_loop
    >>> a = analyze_loop(gpcbench.load_config("configs/paper/incremental.yaml"))
    >>> a.margins.stable, a.plant[0].shape
    (True, (6, 6))
    >>> round(a.metrics()["delay_margin_ms"], 1)
    3.7
    """
    exp = build_experiment(cfg) if experiment is None else experiment
    if not isinstance(exp.policy, GPCPolicy):
        raise ConfigError("analyze: controller.type psd is not supported yet (the margins are for GPC loops)")
    if pose is None:
        at = np.asarray(exp.reference.evaluate(exp.reference.total_time)[0], dtype=float).reshape(3)
    else:
        at = check_array("pose", pose, (3,)).copy()
    plant_ss, force = _plant_model(exp.plant, at, exp.dt)
    if not np.all(np.isfinite(force)):
        raise ConfigError(f"analyze: the plant cannot be held at the pose {at.tolist()}")
    full = _controller_model(exp.observer, exp.policy.controller, at, force)
    # The realization from the blocks' memories holds modes no measurement reaches or no output
    # shows: the incremental integrator's internal-force direction (a pole at exactly 1: driven by
    # nothing, moving nothing) and observer states the GPC law ignores. The margins are those of
    # the transfer function, so they are computed on the minimal realization; the hidden poles are
    # reported beside them.
    K = control.ss(*full, exp.dt)
    minimal = control.minreal(K, tol=MINREAL_TOL, verbose=False)
    controller_ss = (np.asarray(minimal.A, dtype=float).reshape(minimal.nstates, minimal.nstates),
                     np.asarray(minimal.B, dtype=float).reshape(minimal.nstates, K.ninputs),
                     np.asarray(minimal.C, dtype=float).reshape(K.noutputs, minimal.nstates),
                     np.asarray(minimal.D, dtype=float))
    hidden = _removed_poles(np.linalg.eigvals(full[0]), np.linalg.eigvals(controller_ss[0]))
    margins = loop_margins(plant_ss, controller_ss, exp.dt)
    return LoopAnalysis(pose=at, holding_force=force, dt=exp.dt, plant=plant_ss,
                        controller=controller_ss, margins=margins, hidden_poles=hidden,
                        observer=observer_report(exp.observer, exp.dt))


def _removed_poles(full: NDArray[Any], kept: NDArray[Any]) -> NDArray[np.complex128]:
    """Return the poles of `full` left over after matching each pole of `kept` to its nearest one."""
    rest = list(full)
    for pole in kept:
        rest.pop(int(np.argmin(np.abs(np.asarray(rest) - pole))))
    return np.asarray(sorted(rest, key=abs), dtype=complex)


def describe(analysis: LoopAnalysis) -> list[tuple[str, Any]]:
    """Rows (label, value) of the margins for a terminal table."""
    m = analysis.margins
    return [
        ("pose [m, m, rad]", ", ".join(f"{v:.4g}" for v in analysis.pose)),
        ("closed-loop spectral radius", m.spectral_radius),
        ("gain margin, loop at a time [dB]", m.gain_margin_dB),
        ("phase margin, loop at a time [deg]", m.phase_margin_deg),
        ("disk margin, all drives at once", m.disk_margin),
        ("  = simultaneous gain [dB] / phase [deg]", f"{m.disk_gain_margin_dB:.3g} / {m.disk_phase_margin_deg:.3g}"),
        ("delay margin, all drives [ms]", 1e3 * m.delay_margin_s),
        ("observer poles, largest modulus", analysis.observer["poles_abs_max"]),
        ("observer step settling [ms] / overshoot [%]",
         f"{analysis.observer['step_settling_ms']:.3g} / {analysis.observer['step_overshoot_pct']:.3g}"),
    ]
