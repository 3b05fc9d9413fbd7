"""Scalar results of a closed-loop run (the ``metrics.json`` schema of DESIGN.md).

:class:`MetricsAccumulator` is a loop callback that keeps only the few columns
the metrics need (errors, forces, step times), so memory stays small for long
runs; :meth:`MetricsAccumulator.result` turns them into the nested dict.

Health
------
``health`` says whether a run is sound, beyond how well it tracked, and ``warnings`` lists what
is not (one line each, ``<code>: <text>``, the codes in :data:`WARNING_CODES`):

- ``saturated_fraction`` [-]: samples with at least one drive command clipped at the force limit,
  over all samples. Any saturated sample is a ``saturation`` warning: the loop was not the linear
  controller it was designed as.
- ``limit_cycle_amplitude_mm``: in the steady-state window (the last ``steady_state_window``
  seconds, the same samples as ``tracking.steady_state_position_mm``), the x and z position
  errors w − y, each with its mean removed; the amplitude is half their peak-to-peak, the larger
  of the two axes [mm]. A pure sinusoid of amplitude a gives a.
- ``oscillation_frequency_Hz``: the dominant bin of the FFT of that axis's mean-removed error
  [Hz], bin i at i / (n dt); None unless the amplitude exceeds :data:`LIMIT_CYCLE_COUNTS`
  encoder counts and the dominant bin holds at least :data:`OSCILLATION_MIN_CYCLES` periods in
  the window (a slower change is settling or drift, not a sustained oscillation). A frequency is
  an ``oscillation`` warning.
- ``estimate_error_rms_mm``: RMS over the run of the Euclidean (x, z) distance between the
  observer's pose estimate (``StepRecord.x_hat[:2]``) and the true pose [mm]. Above
  :data:`ESTIMATE_ERROR_COUNTS` counts it is an ``estimate`` warning.
- ``warning_count``: the length of ``warnings`` (so sweep gates can ask for none).

``stability`` (``spectral_radius``, ``gain_margin_dB``, ``phase_margin_deg``, ``disk_margin``,
``delay_margin_ms``) holds the margins of the linearized loop when the run path analysed it
(:func:`gpcbench.analysis.analyze_loop`; null otherwise, e.g. for PSD; a margin that is
infinite is null too). An unstable linearization, a disk margin below :data:`DISK_MARGIN_MIN` or a
delay margin below :data:`DELAY_MARGIN_MIN_S` is a ``stability`` warning.
"""

from __future__ import annotations

import array
import math

import numpy as np

from gpcbench.simulate import StepRecord

#: Encoder counts of limit-cycle amplitude above which a steady-state oscillation counts as
#: sustained. Quantization alone makes a loop with integral action hunt by about one count
#: (±0.5 count of error); 5 counts (≈ 8 µm with the default 1.67 µm/count) is well above that
#: and still far below the 0.1 mm scale of the paper's tracking errors.
LIMIT_CYCLE_COUNTS = 5.0
#: Periods the dominant FFT bin must fit into the steady-state window to be an oscillation
#: (bin index ≥ 2): one period per window is indistinguishable from settling or drift.
OSCILLATION_MIN_CYCLES = 2
#: RMS estimate error, in encoder counts, above which the estimate is "far from the truth". The
#: quantization floor is count/√12 ≈ 0.29 count, and the paper configs measure 0.29–0.31 count
#: (0.49–0.52 µm) over the whole S trajectory, the observer's lag at the peak acceleration
#: included: 5 counts is over fifteen times that, an observer that has lost the robot.
ESTIMATE_ERROR_COUNTS = 5.0
#: Balanced disk margin below which the loop is fragile: α = 0.1 tolerates only ±0.87 dB of gain
#: or ±5.7° of phase on all four drives at once.
DISK_MARGIN_MIN = 0.1
#: Delay margin below which the loop is fragile [s]: a real drive's current loop (a 1–2 ms first-order
#: lag, issue 14) acts on the loop about as a delay of its time constant; a loop that cannot take 1 ms
#: more delay is destabilized by such a drive.
DELAY_MARGIN_MIN_S = 1e-3
#: The codes that start each line of ``warnings``.
WARNING_CODES = ("saturation", "oscillation", "estimate", "stability")
#: Encoder resolution used when none is given [m]: the default robot's screw_lead /
#: (gear_ratio counts_per_rev) = 0.010 / (3 · 2000) ≈ 1.67 µm (a test holds it to the plant's).
DEFAULT_COUNT_SIZE = 0.010 / (3.0 * 2000)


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
    count_size : float > 0, optional
        Encoder resolution at the carriage [m/count] (``Plant.resolution``): the unit of the
        oscillation and estimate-error thresholds.

    Examples
    --------
    A 0.05 mm, 5 Hz sinusoid in x over the whole (steady-state) window:

    >>> import numpy as np
    >>> from gpcbench.metrics import MetricsAccumulator
    >>> from gpcbench.simulate import StepRecord
    >>> acc = MetricsAccumulator(0.01, steady_state_window=1.0)
    >>> z3, z4 = np.zeros(3), np.zeros(4)
    >>> for k in range(100):
    ...     y = np.array([5e-5 * np.sin(2 * np.pi * 5.0 * k * 0.01 + 0.3), 0.0, 0.0])
    ...     x_hat = np.concatenate([y, np.zeros(6)])  # an exact estimate
    ...     acc(StepRecord(k, k * 0.01, z3, z3, z3, y, z3, z4, z4, z4, y, 0.0, 0.0, x_hat, z4, z4,
    ...                    np.zeros(4, bool), 0.0, None, 1e-4, {}, 0.0))
    >>> m = acc.result(status="completed", stop_reason=None, controller="psd", wall_time_s=1.0)
    >>> round(m["health"]["limit_cycle_amplitude_mm"], 4), m["health"]["oscillation_frequency_Hz"]
    (0.05, 5.0)
    >>> m["warnings"][0].split(":")[0], m["health"]["warning_count"]
    ('oscillation', 1)
    """

    def __init__(self, dt: float, steady_state_window: float,
                 constraints: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None = None,
                 count_size: float = DEFAULT_COUNT_SIZE) -> None:
        self.dt = float(dt)
        self.window = float(steady_state_window)
        self.count_size = float(count_size)
        self._limits = constraints
        # Per-sample values as packed float64 (8 bytes each, no object per value or per
        # sample: a 10-minute run has 30 000 samples); vectors flattened row after row.
        self._err_xz = array.array("d")
        self._estimate = array.array("d")
        self._commanded = array.array("d")
        self._active_steps = 0
        self._iterations_max = 0
        self._pos = array.array("d")
        self._rot = array.array("d")
        self._force = array.array("d")
        self._internal = array.array("d")
        self._step = array.array("d")
        self._saturated = 0

    def __call__(self, rec: StepRecord) -> None:
        """Record one sample."""
        err = rec.ref - rec.y
        self._err_xz.frombytes(_row(err[:2], 2))
        self._estimate.append(math.hypot(rec.x_hat[0] - rec.y[0], rec.x_hat[1] - rec.y[1]))
        self._pos.append(math.hypot(err[0], err[1]))
        self._rot.append(abs(err[2]))
        self._force.frombytes(_row(rec.applied, 4))
        self._internal.append(rec.internal_force)
        self._step.append(rec.step_time)
        if rec.saturated.any():
            self._saturated += 1
        if self._limits is not None:
            self._commanded.frombytes(_row(rec.commanded, 4))
            if rec.active_set:
                self._active_steps += 1
            if rec.qp_iterations is not None:
                self._iterations_max = max(self._iterations_max, rec.qp_iterations)

    @property
    def steps(self) -> int:
        """Samples recorded so far."""
        return len(self._pos)

    def result(
        self, *, status: str, stop_reason: str | None, controller: str, wall_time_s: float,
        stability: dict[str, float | None] | None = None,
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
        stability : dict, optional
            The ``stability`` section (keys :data:`STABILITY_KEYS`, from
            :meth:`gpcbench.analysis.LoopAnalysis.metrics`); None: not analysed (all null).
        """
        n = self.steps
        pos = np.asarray(self._pos)
        rot = np.asarray(self._rot)
        forces = np.asarray(self._force).reshape(-1, 4)
        internal = np.asarray(self._internal)
        step_us = np.asarray(self._step) * 1e6
        tail = max(1, int(round(self.window / self.dt)))

        def stat(fn, arr, scale=1.0):
            return _finite_or_none(fn(arr) * scale) if arr.size else None

        def rms(arr):
            return float(np.sqrt(np.mean(np.square(arr))))

        health = self._health(tail)
        stable = _stability_section(stability)
        warnings = self._warnings(health, stable, forces.shape[0])
        health["warning_count"] = len(warnings)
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
            "stability": stable,
            "health": health,
            "warnings": warnings,
        }

    def _health(self, tail: int) -> dict:
        """Return the ``health`` section without ``warning_count`` (definitions: module docstring)."""
        n = self.steps
        amplitude: float | None = None
        frequency: float | None = None
        window = np.asarray(self._err_xz[-2 * tail:]).reshape(-1, 2)
        if window.shape[0] >= 2 and np.all(np.isfinite(window)):
            centred = window - window.mean(axis=0)
            half_pp = 0.5 * (centred.max(axis=0) - centred.min(axis=0))
            axis = int(np.argmax(half_pp))
            amplitude = float(half_pp[axis])
            spectrum = np.abs(np.fft.rfft(centred[:, axis]))
            dominant = int(np.argmax(spectrum[1:])) + 1 if spectrum.size > 1 else 0
            if amplitude > LIMIT_CYCLE_COUNTS * self.count_size and dominant >= OSCILLATION_MIN_CYCLES:
                frequency = dominant / (window.shape[0] * self.dt)
        estimate = np.asarray(self._estimate)
        return {
            "saturated_fraction": self._saturated / n if n else None,
            "limit_cycle_amplitude_mm": None if amplitude is None else 1e3 * amplitude,
            "oscillation_frequency_Hz": frequency,
            "estimate_error_rms_mm": (_finite_or_none(1e3 * float(np.sqrt(np.mean(estimate ** 2))))
                                      if estimate.size else None),
        }

    def _warnings(self, health: dict, stability: dict[str, float | None], n: int) -> list[str]:
        """Return the ``warnings`` lines for the health and stability sections."""
        out = []
        if self._saturated:
            out.append(f"saturation: {self._saturated} of {n} samples ({100 * health['saturated_fraction']:.1f} %) "
                       "had a drive command clipped at the force limit")
        if health["oscillation_frequency_Hz"] is not None:
            out.append(f"oscillation: sustained {health['oscillation_frequency_Hz']:.3g} Hz oscillation of "
                       f"{health['limit_cycle_amplitude_mm']:.3g} mm amplitude in the steady-state window "
                       f"(> {LIMIT_CYCLE_COUNTS:g} counts = {1e3 * LIMIT_CYCLE_COUNTS * self.count_size:.3g} mm)")
        est = health["estimate_error_rms_mm"]
        est_limit = ESTIMATE_ERROR_COUNTS * self.count_size
        if est is None and self.steps:
            out.append("estimate: the observer's estimate is not finite")
        elif est is not None and est > 1e3 * est_limit:
            out.append(f"estimate: the observer's pose estimate is {1e3 * est:.3g} µm RMS from the true pose "
                       f"(> {ESTIMATE_ERROR_COUNTS:g} counts = {1e6 * est_limit:.3g} µm)")
        rho, disk, delay = (stability[k] for k in ("spectral_radius", "disk_margin", "delay_margin_ms"))
        if rho is not None and rho >= 1.0:
            out.append(f"stability: the linearized loop is unstable (closed-loop spectral radius {rho:.4g} >= 1)")
        else:
            if disk is not None and disk < DISK_MARGIN_MIN:
                out.append(f"stability: disk margin {disk:.3g} < {DISK_MARGIN_MIN:g} (fragile to simultaneous "
                           "gain/phase changes at the drives)")
            if delay is not None and delay < 1e3 * DELAY_MARGIN_MIN_S:
                out.append(f"stability: delay margin {delay:.3g} ms < {1e3 * DELAY_MARGIN_MIN_S:g} ms "
                           "(a drive's current-loop lag can destabilize it)")
        return out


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


def _row(values: np.ndarray, n: int) -> bytes:
    """Return the float64 bytes of one sample's vector of `n` values (for the packed buffers)."""
    row = np.asarray(values, dtype=float)
    if row.size != n:
        raise ValueError(f"expected {n} values per sample, got shape {row.shape}")
    return row.tobytes()


#: Keys of the ``stability`` section, in order.
STABILITY_KEYS = ("spectral_radius", "gain_margin_dB", "phase_margin_deg", "disk_margin", "delay_margin_ms")


def _stability_section(stability: dict[str, float | None] | None) -> dict[str, float | None]:
    """Return the ``stability`` section: every key of :data:`STABILITY_KEYS`, non-finite values as None."""
    given = stability or {}
    out: dict[str, float | None] = {}
    for key in STABILITY_KEYS:
        value = given.get(key)
        out[key] = None if value is None else _finite_or_none(float(value))
    return out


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
    *(f"stability.{key}" for key in STABILITY_KEYS),
    "health.saturated_fraction",
    "health.limit_cycle_amplitude_mm",
    "health.oscillation_frequency_Hz",
    "health.estimate_error_rms_mm",
    "health.warning_count",
)

#: Metrics that depend on the machine's speed; left out of reproducibility comparisons.
TIMING_KEYS = tuple(k for k in METRIC_KEYS if k.startswith("timing."))
