"""Safety logic: force saturation, workspace and stroke limits, singular poses, faults.

The paper's control circuit has "safety logical blocks" beside the controller.
Here they do two things every sample: clip the commanded drive forces to the
allowed range (counted, never a stop by itself) and decide whether the run must
stop, with a reason a user can act on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SafetyLimits:
    """Limits checked every sample.

    Attributes
    ----------
    max_drive_force : float
        Commanded forces are clipped to +-this [N].
    position_limit : tuple of float
        |x|, |z| limits of the true pose [m].
    rotation_limit : float
        |psi| limit [rad].
    stroke : float
        |q_i| limit of every drive position [m].
    max_condition_number : float
        cond(J) above this counts as a singular pose [-].
    max_tracking_error : float
        Position error above this counts as divergence [m].
    max_saturated_steps : int or None
        Consecutive saturated samples that stop the run; None = never.
    """

    max_drive_force: float = 160.0
    position_limit: tuple[float, float] = (0.15, 0.15)
    rotation_limit: float = 0.2617993877991494
    stroke: float = 0.20
    max_condition_number: float = 50.0
    max_tracking_error: float = 0.05
    max_saturated_steps: int | None = None


class SafetyMonitor:
    """Per-sample safety checks; ``step`` clips the command and reports a stop reason.

    Parameters
    ----------
    limits : SafetyLimits
        The limits to enforce.
    """

    def __init__(self, limits: SafetyLimits) -> None:
        self.limits = limits
        self.saturated_steps = 0
        self._consecutive = 0

    def reset(self) -> None:
        """Clear the counters."""
        self.saturated_steps = 0
        self._consecutive = 0

    def check_state(
        self, y: np.ndarray, q: np.ndarray, cond_j: float, position_error: float
    ) -> str | None:
        """Stop reason for the true state, or None when it is safe.

        Parameters
        ----------
        y : (3,) ndarray
            True pose [m, m, rad].
        q : (4,) ndarray
            True drive positions [m].
        cond_j : float
            Condition number of J at y.
        position_error : float
            Euclidean (x, z) tracking error [m].
        """
        lim = self.limits
        # Plain floats: a handful of values, checked every sample.
        y_list, q_list = np.asarray(y, dtype=float).tolist(), np.asarray(q, dtype=float).tolist()
        if not (all(map(math.isfinite, y_list)) and all(map(math.isfinite, q_list))):
            return "non-finite plant state (the simulation diverged)"
        for axis, value, bound in (("x", y[0], lim.position_limit[0]), ("z", y[1], lim.position_limit[1])):
            if abs(value) > bound:
                return f"workspace limit: |{axis}| = {abs(value) * 1e3:.1f} mm > {bound * 1e3:.1f} mm"
        if abs(y[2]) > lim.rotation_limit:
            return (
                f"workspace limit: |psi| = {np.degrees(abs(y[2])):.2f} deg > "
                f"{np.degrees(lim.rotation_limit):.2f} deg"
            )
        q_abs = [abs(v) for v in q_list]
        worst = q_abs.index(max(q_abs))
        if q_abs[worst] > lim.stroke:
            return (
                f"drive stroke limit: |q{worst + 1}| = {abs(q[worst]) * 1e3:.1f} mm > "
                f"{lim.stroke * 1e3:.1f} mm"
            )
        if not np.isfinite(cond_j) or cond_j > lim.max_condition_number:
            return f"singular pose: cond(J) = {cond_j:.3g} > {lim.max_condition_number:g}"
        if not np.isfinite(position_error) or position_error > lim.max_tracking_error:
            return (
                f"diverging: position error {position_error * 1e3:.1f} mm > "
                f"{lim.max_tracking_error * 1e3:.1f} mm"
            )
        return None

    def limit_command(self, command: np.ndarray) -> tuple[np.ndarray, np.ndarray, str | None]:
        """Clip a drive-force command and count saturation.

        Parameters
        ----------
        command : (4,) ndarray
            Commanded drive forces [N].

        Returns
        -------
        applied : (4,) ndarray
            Clipped forces [N] (zeros when the command is not finite).
        saturated : (4,) ndarray of bool
            Which drives were clipped.
        reason : str or None
            Stop reason (non-finite command, or too many saturated samples).
        """
        if not all(map(math.isfinite, np.asarray(command, dtype=float).ravel().tolist())):
            return np.zeros_like(command), np.zeros(command.shape, dtype=bool), (
                "non-finite drive-force command from the controller"
            )
        bound = self.limits.max_drive_force
        saturated = np.abs(command) > bound
        # Same values as np.clip(command, -bound, bound) for finite input, without its wrapper.
        applied = np.minimum(np.maximum(command, -bound), bound)
        reason = None
        if saturated.any():
            self.saturated_steps += 1
            self._consecutive += 1
            cap = self.limits.max_saturated_steps
            if cap is not None and self._consecutive >= cap:
                reason = f"drive forces saturated for {self._consecutive} consecutive samples"
        else:
            self._consecutive = 0
        return applied, saturated, reason
