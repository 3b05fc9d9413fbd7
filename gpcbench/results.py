"""What an experiment returns: the in-memory :class:`SimulationResult` and the :class:`RunResult`.

:class:`TraceRecorder` is the loop callback that fills the arrays of a
:class:`SimulationResult`, one row per logged sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gpcbench.simulate import StepRecord

__all__ = ["RunResult", "SimulationResult", "TraceRecorder"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """One closed-loop experiment in memory: one row per logged sample k = 0 .. n-1.

    Returned by :func:`gpcbench.simulate_experiment`; :func:`gpcbench.run_experiment` returns it
    as ``RunResult.simulation``. The arrays are the values the run.mcap of the same run holds.

    Examples
    --------
    >>> import gpcbench
    >>> cfg = gpcbench.load_config({"trajectory": {"type": "point", "duration": 0.4, "hold": 0.2},
    ...                             "simulation": {"steady_state_window": 0.1, "settle_time": 0.1}})
    >>> sim = gpcbench.simulate_experiment(cfg)
    >>> sim.status, len(sim), sim.outputs.shape, sim.inputs.shape, sim.states.shape, sim.estimate.shape
    ('completed', 30, (30, 3), (30, 4), (30, 6), (30, 9))
    >>> sim.metrics["steps"] == len(sim.time)
    True
    """

    time: Array
    """t_k = k dt [s], shape (n,)."""
    outputs: Array
    """True platform pose y = [x, z, psi] [m, m, rad], shape (n, 3)."""
    reference: Array
    """Reference pose w(t_k) [m, m, rad], shape (n, 3)."""
    inputs: Array
    """Applied drive forces (after the safety clip) [N], shape (n, 4)."""
    states: Array
    """True plant state [y, y'] [m, m, rad, m/s, m/s, rad/s], shape (n, 6)."""
    estimate: Array
    """Observer estimate x_hat, shape (n, nx_hat); [y, y', y''] (n, 9) for the Kalman observer."""
    metrics: dict[str, Any]
    """The same dict metrics.json holds (tracking, effort, timing, status)."""
    status: str
    """completed | safety_stop | interrupted | failed."""
    stop_reason: str | None = None
    """Why the run ended early, or None."""

    def __len__(self) -> int:
        """Return the number of samples n."""
        return int(self.time.shape[0])


@dataclass(frozen=True, eq=False)
class RunResult:
    """What :func:`gpcbench.run_experiment` returns: the run directory and the in-memory result.

    Examples
    --------
    >>> import gpcbench, tempfile
    >>> cfg = gpcbench.load_config({"trajectory": {"type": "point", "duration": 0.4, "hold": 0.2},
    ...                             "simulation": {"steady_state_window": 0.1, "settle_time": 0.1}})
    >>> res = gpcbench.run_experiment(cfg, out=tempfile.mkdtemp(), report=False)
    >>> res.status, (res.run_dir / "metrics.json").is_file(), res.metrics == res.simulation.metrics
    ('completed', True, True)
    """

    run_dir: Path
    """The final run directory (config.yaml, meta.json, run.mcap, metrics.json, figures/)."""
    status: str
    """completed | safety_stop | interrupted | failed."""
    metrics: dict[str, Any]
    """The content of metrics.json."""
    simulation: SimulationResult
    """The arrays of the run (empty when it failed before the loop started)."""
    report_error: str | None = None
    """Why the figures could not be drawn (also in meta.json), or None."""


@dataclass
class TraceRecorder:
    """Loop callback keeping the arrays of a :class:`SimulationResult`.

    Parameters
    ----------
    capacity : int
        Expected number of samples (rows are preallocated; more are accepted).
    """

    capacity: int
    n: int = 0
    _columns: dict[str, Array] = field(default_factory=dict, repr=False)

    def __call__(self, rec: StepRecord) -> None:
        """Store one sample."""
        i = self.n
        if i == 0 or i >= self._columns["time"].shape[0]:
            self._grow(rec)
        c = self._columns
        c["time"][i] = rec.t
        c["outputs"][i] = rec.y
        c["reference"][i] = rec.ref
        c["inputs"][i] = rec.applied
        c["velocity"][i] = rec.ydot
        c["estimate"][i] = rec.x_hat
        self.n = i + 1

    def _grow(self, rec: StepRecord) -> None:
        rows = max(self.capacity, 2 * self.n, 1)
        widths = {"time": 0, "outputs": 3, "reference": 3, "inputs": 4, "velocity": 3,
                  "estimate": int(np.size(rec.x_hat))}
        new = {key: np.zeros((rows, w) if w else rows) for key, w in widths.items()}
        for key, old in self._columns.items():
            new[key][: self.n] = old[: self.n]
        self._columns = new

    def result(self, metrics: dict[str, Any], status: str, stop_reason: str | None) -> SimulationResult:
        """Return the recorded samples with the run's metrics and status."""
        c, n = self._columns, self.n
        if not c:
            return SimulationResult(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 4)),
                                    np.zeros((0, 6)), np.zeros((0, 0)), metrics, status, stop_reason)
        return SimulationResult(
            time=c["time"][:n].copy(),
            outputs=c["outputs"][:n].copy(),
            reference=c["reference"][:n].copy(),
            inputs=c["inputs"][:n].copy(),
            states=np.hstack([c["outputs"][:n], c["velocity"][:n]]),
            estimate=c["estimate"][:n].copy(),
            metrics=metrics,
            status=status,
            stop_reason=stop_reason,
        )
