"""Scalar results of a closed-loop run (the ``metrics.json`` schema of DESIGN.md).

:class:`MetricsAccumulator` is a loop callback that keeps only the few columns
the metrics need (errors, forces, step times), so memory stays small for long
runs; :meth:`MetricsAccumulator.result` turns them into the nested dict.
"""

from __future__ import annotations

import math

import numpy as np

from gpcbench.simulate import StepRecord


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


class MetricsAccumulator:
    """Collects per-sample quantities and computes the run's metrics.

    Parameters
    ----------
    dt : float
        Sample time [s].
    steady_state_window : float
        Steady-state metrics average the last this many seconds [s].
    constraints : (lower (4,), upper (4,), rate (4,) or None), optional
        Force bounds [N] and rate limit [N/s] of a constrained GPC; the ``constraints``
        section measures the commanded forces against them (None: that section is null).
    """

    def __init__(self, dt: float, steady_state_window: float,
                 constraints: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None = None) -> None:
        self.dt = float(dt)
        self.window = float(steady_state_window)
        self._limits = constraints
        self._commanded: list[np.ndarray] = []
        self._active_steps = 0
        self._iterations_max = 0
        self._pos: list[float] = []
        self._rot: list[float] = []
        self._force: list[np.ndarray] = []
        self._internal: list[float] = []
        self._step: list[float] = []
        self._saturated = 0

    def __call__(self, rec: StepRecord) -> None:
        """Record one sample."""
        err = rec.ref - rec.y
        self._pos.append(math.hypot(err[0], err[1]))
        self._rot.append(abs(err[2]))
        self._force.append(rec.applied)
        self._internal.append(rec.internal_force)
        self._step.append(rec.step_time)
        if rec.saturated.any():
            self._saturated += 1
        if self._limits is not None:
            self._commanded.append(rec.commanded)
            if rec.active_set:
                self._active_steps += 1
            if rec.qp_iterations is not None:
                self._iterations_max = max(self._iterations_max, rec.qp_iterations)

    @property
    def steps(self) -> int:
        """Samples recorded so far."""
        return len(self._pos)

    def result(
        self, *, status: str, stop_reason: str | None, controller: str, wall_time_s: float
    ) -> dict:
        """Return the metrics.json content.

        Parameters
        ----------
        status : str
            completed | safety_stop | interrupted | failed.
        stop_reason : str or None
            Why the run ended early.
        controller : str
            gpc-absolute | gpc-incremental | psd.
        wall_time_s : float
            Wall-clock time of the loop [s].
        """
        n = self.steps
        pos = np.asarray(self._pos)
        rot = np.asarray(self._rot)
        forces = np.asarray(self._force).reshape(-1, 4) if n else np.zeros((0, 4))
        internal = np.asarray(self._internal)
        step_us = np.asarray(self._step) * 1e6
        tail = max(1, int(round(self.window / self.dt)))

        def stat(fn, arr, scale=1.0):
            return _finite_or_none(fn(arr) * scale) if arr.size else None

        def rms(arr):
            return float(np.sqrt(np.mean(np.square(arr))))

        return {
            "status": status,
            "stop_reason": stop_reason,
            "controller": controller,
            "steps": n,
            "sample_time_s": self.dt,
            "tracking": {
                "position_rms_mm": stat(rms, pos, 1e3),
                "position_max_mm": stat(np.max, pos, 1e3),
                "rotation_rms_mrad": stat(rms, rot, 1e3),
                "rotation_max_mrad": stat(np.max, rot, 1e3),
                "steady_state_position_mm": stat(np.mean, pos[-tail:], 1e3),
                "steady_state_rotation_mrad": stat(np.mean, rot[-tail:], 1e3),
            },
            "effort": {
                "drive_force_rms_N": stat(rms, forces),
                "drive_force_max_N": stat(lambda a: np.max(np.abs(a)), forces),
                "internal_force_rms_N": stat(rms, internal),
                "saturated_steps": int(self._saturated),
            },
            "constraints": self._constraint_metrics(),
            "timing": {
                "controller_step_median_us": stat(np.median, step_us),
                "controller_step_p95_us": stat(lambda a: np.percentile(a, 95), step_us),
                "controller_step_max_us": stat(np.max, step_us),
                "deadline_misses": int(np.sum(step_us > self.dt * 1e6)),
                "wall_time_s": float(wall_time_s),
                "realtime_factor": _finite_or_none(n * self.dt / wall_time_s) if wall_time_s > 0 else None,
            },
        }


    def _constraint_metrics(self) -> dict:
        """Measure the commanded forces against the constrained GPC's limits (``constraints``)."""
        keys = ("active_steps", "max_violation_N", "max_rate_violation_N_per_s", "solver_iterations_max")
        if self._limits is None:
            return dict.fromkeys(keys)
        lower, upper, rate = self._limits
        cmd = np.asarray(self._commanded).reshape(-1, 4)
        over = np.maximum(cmd - upper, lower - cmd) if cmd.size else np.zeros((0, 4))
        viol = float(max(0.0, over.max())) if over.size else 0.0
        rate_viol: float | None = None
        if rate is not None:
            steps = np.abs(np.diff(cmd, axis=0)) / self.dt
            rate_viol = float(max(0.0, (steps - rate).max())) if steps.size else 0.0
        values = (self._active_steps, _finite_or_none(viol),
                  None if rate_viol is None else _finite_or_none(rate_viol), self._iterations_max)
        return dict(zip(keys, values, strict=True))


#: Metric keys a sweep gate may name (dotted, as in metrics.json).
METRIC_KEYS = (
    "steps",
    "tracking.position_rms_mm",
    "tracking.position_max_mm",
    "tracking.rotation_rms_mrad",
    "tracking.rotation_max_mrad",
    "tracking.steady_state_position_mm",
    "tracking.steady_state_rotation_mrad",
    "effort.drive_force_rms_N",
    "effort.drive_force_max_N",
    "effort.internal_force_rms_N",
    "effort.saturated_steps",
    "constraints.active_steps",
    "constraints.max_violation_N",
    "constraints.max_rate_violation_N_per_s",
    "constraints.solver_iterations_max",
    "timing.controller_step_median_us",
    "timing.controller_step_p95_us",
    "timing.controller_step_max_us",
    "timing.deadline_misses",
    "timing.wall_time_s",
    "timing.realtime_factor",
)

#: Metrics that depend on the machine's speed; left out of reproducibility comparisons.
TIMING_KEYS = tuple(k for k in METRIC_KEYS if k.startswith("timing."))
