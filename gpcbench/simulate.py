"""The closed loop: plant -> encoders -> forward kinematics -> observer -> controller -> safety -> plant.

One function, :func:`simulate`, runs the loop at the sample time and hands every
sample to a callback as a :class:`StepRecord`. It does no file I/O; logging,
metrics and progress bars are callbacks. The controller's whole step (forward
kinematics from the encoder counts, observer, policy) is timed with
``time.perf_counter`` (``StepRecord.step_time``).

Sample k, at t_k = k dt:

1. the encoders are read and the pose y is found by least-squares forward
   kinematics (from its closed-form start, one Gauss-Newton step for consistent counts;
   the previous pose as a warm start needs three);
2. the observer estimates [y, y', y''];
3. the policy (GPC or PSD) computes the drive-force command for [t_k, t_k+1);
4. the safety logic clips it (the controller's own limit) and checks the true state; the observer
   takes the limited command (``observer.update``) and predicts the next sample with it;
5. the record is streamed, then the plant advances by dt under a zero-order hold.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from gpcbench.errors import SimulationError
from gpcbench.plant import Plant
from gpcbench.preview import SampledReference
from gpcbench.robot import SlidingStar
from gpcbench.safety import SafetyMonitor

#: Errors from the numerics that mean "the controller cannot produce a command".
NUMERICAL_FAULTS = (np.linalg.LinAlgError, FloatingPointError, ZeroDivisionError, OverflowError, ValueError)


def _first_line(exc: BaseException) -> str:
    text = str(exc)
    return text.splitlines()[0] if text else ""


@dataclass(slots=True)
class ControlAction:
    """What a policy returns for one sample."""

    command: np.ndarray
    """Commanded drive forces [N], shape (4,), before the safety clip."""
    cost: float | None = None
    """Criterion value (GPC) or None."""
    stage_times: dict[str, float] = field(default_factory=dict)
    """Seconds per stage of the controller step."""
    active_set: int | None = None
    """Constrained GPC: size of the active set of the solve; None without constraints."""
    qp_iterations: int | None = None
    """Constrained GPC: active-set changes of the solve; None without constraints."""
    stop_reason: str | None = None
    """Set when the controller cannot meet its constraints (hard): the run stops with it."""


class Policy(Protocol):
    """A controller seen by the loop."""

    def reset(self) -> None:
        """Forget all internal state."""

    def step(self, k: int, t: float, x_hat: np.ndarray, q_meas: np.ndarray) -> ControlAction:
        """Command for sample k at time t [s] from the estimate x_hat (9,) and encoders q_meas (4,)."""


class Observer(Protocol):
    """A state observer giving [y, y', y''] (9,) from the measured pose (3,)."""

    def reset(self, y0: np.ndarray, ydot0: np.ndarray | None = None) -> None:
        """Initialise at pose y0."""

    def step(self, y_meas: np.ndarray) -> np.ndarray:
        """Estimate after the measurement y_meas."""

    def update(self, force: np.ndarray) -> None:
        """Take the drive forces the controller sent for the sample (after its limit)."""


class Reference(Protocol):
    """The reference trajectory."""

    def evaluate(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose, velocity and acceleration at t."""


@dataclass(slots=True)
class StepRecord:
    """Everything known about one sample; the unit streamed to callbacks."""

    k: int
    t: float
    ref: np.ndarray
    ref_vel: np.ndarray
    ref_acc: np.ndarray
    y: np.ndarray
    ydot: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_meas: np.ndarray
    y_meas: np.ndarray
    fk_residual: float
    consistency_residual: float
    x_hat: np.ndarray
    commanded: np.ndarray
    applied: np.ndarray
    saturated: np.ndarray
    internal_force: float
    cost: float | None
    step_time: float
    stage_times: dict[str, float]
    observer_time: float
    forward_kinematics_time: float = 0.0
    active_set: int | None = None
    qp_iterations: int | None = None


@dataclass
class LoopOutcome:
    """How the loop ended."""

    status: str
    """completed | safety_stop | interrupted."""
    stop_reason: str | None
    steps: int
    """Samples completed (records streamed)."""
    saturated_steps: int


def simulate(
    plant: Plant,
    robot: SlidingStar,
    observer: Observer,
    policy: Policy,
    reference: Reference,
    safety: SafetyMonitor,
    n_steps: int,
    dt: float,
    callback: Callable[[StepRecord], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    settle_steps: int = 0,
) -> LoopOutcome:
    """Run the closed loop for ``n_steps`` samples.

    Parameters
    ----------
    plant : gpcbench.plant.Plant
        The simulated robot, already reset to its initial state.
    robot : SlidingStar
        The nominal robot used for forward kinematics (the controller's knowledge).
    observer : Observer
        State observer; reset here at the first measured pose.
    policy : Policy
        GPC or PSD adapter.
    reference : Reference
        Reference trajectory w(t).
    safety : SafetyMonitor
        Clips commands and decides stops.
    n_steps : int
        Samples to run.
    dt : float
        Sample time [s].
    callback : callable, optional
        Called with each :class:`StepRecord` (logging, metrics, progress).
    should_stop : callable, optional
        Polled every sample; True ends the run as ``interrupted``.
    settle_steps : int, optional
        Samples run before t = 0 with the reference held at its start pose, as in
        a lab run where the controller already holds the robot when the
        trajectory starts (integrators and observer settled). They are neither
        streamed nor counted; the safety logic is active during them.

    Returns
    -------
    LoopOutcome
    """
    policy.reset()
    safety.reset()
    # w(t_k) by lookup in blocks evaluated at once (bit-for-bit the trajectory's values).
    grid = SampledReference(reference, dt)
    status, reason = "completed", None
    steps = 0
    first = -int(settle_steps)
    for k in range(first, n_steps):
        if should_stop is not None and should_stop():
            status, reason = "interrupted", "interrupted by signal"
            break
        t = k * dt
        ref, ref_vel, ref_acc = (np.asarray(a, dtype=float).reshape(3) for a in grid.evaluate(t))
        try:
            q_meas = plant.measure()
            # The controller's step, as a real one does it each sample: encoders -> forward
            # kinematics -> observer -> policy (reading the encoders is the plant's, not timed).
            t_fk = time.perf_counter()
            y_meas, fk_residual = robot.forward_kinematics(q_meas)
            t0 = time.perf_counter()
            if k == first:
                observer.reset(y_meas)
            x_hat = observer.step(y_meas)
            t1 = time.perf_counter()
            fault = None
            try:
                action = policy.step(k, t, x_hat, q_meas)
            except NUMERICAL_FAULTS as exc:
                action = ControlAction(command=np.full(4, np.nan))
                fault = f"controller failed: {type(exc).__name__}: {_first_line(exc)}"
            t2 = time.perf_counter()
            consistency = robot.consistency_residual(q_meas)  # a diagnostic of the log, not the controller's

            applied, saturated, clip_reason = safety.limit_command(np.asarray(action.command, dtype=float))
            t3 = time.perf_counter()
            if all(map(math.isfinite, applied.tolist())):
                observer.update(applied)  # the model-based observer predicts with what was sent
            t4 = time.perf_counter()
            y, ydot = plant.y, plant.ydot
            q = robot_true_q = plant.true_drive_positions()
            dq = plant.robot.jacobian(y) @ ydot
            err = ref - y
            position_error = float(np.hypot(err[0], err[1]))
            finite = all(map(math.isfinite, y.tolist()))
            cond_j = plant.robot.condition_number(y) if finite else float("nan")
            state_reason = safety.check_state(y, robot_true_q, cond_j, position_error)
            internal = float(plant.robot.internal_force(y, applied)) if finite else float("nan")
        except NUMERICAL_FAULTS as exc:  # the model or the plant cannot be evaluated at this state
            status = "safety_stop"
            reason = f"numerical fault at t = {t:.3f} s: {type(exc).__name__}: {_first_line(exc)}"
            break
        record = StepRecord(
            k=k, t=t, ref=ref, ref_vel=ref_vel, ref_acc=ref_acc, y=y, ydot=ydot, q=q, dq=dq,
            q_meas=q_meas, y_meas=y_meas, fk_residual=float(fk_residual),
            consistency_residual=float(consistency), x_hat=x_hat, commanded=np.asarray(action.command, dtype=float),
            applied=applied, saturated=saturated, internal_force=internal, cost=action.cost,
            step_time=t2 - t_fk + t4 - t3, stage_times=action.stage_times, observer_time=t1 - t0 + t4 - t3,
            forward_kinematics_time=t0 - t_fk,
            active_set=action.active_set, qp_iterations=action.qp_iterations,
        )
        if callback is not None and k >= 0:
            callback(record)
        steps = max(k + 1, 0)
        reason = fault or action.stop_reason or state_reason or clip_reason
        if reason is not None:
            status = "safety_stop"
            if k < 0:
                reason += f" (during the settle phase, t = {t:.2f} s, before the reference starts)"
            break
        try:
            plant.step(applied)
        except SimulationError as exc:
            status, reason = "safety_stop", f"plant diverged: {exc}"
            break
        except NUMERICAL_FAULTS as exc:
            status, reason = "safety_stop", f"plant diverged: {type(exc).__name__}: {_first_line(exc)}"
            break
    return LoopOutcome(status=status, stop_reason=reason, steps=steps, saturated_steps=safety.saturated_steps)
