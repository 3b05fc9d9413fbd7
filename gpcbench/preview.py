"""The reference on the sample grid: evaluate and preview lookups in precomputed chunks.

The closed loop asks the reference for w(t_k) at every sample (and GPC for the
preview w(t_k + dt), ..., w(t_k + N dt)). Each of those is a handful of numpy calls on
a few numbers, which costs more than a GPC solve (~60 µs for a 10-sample preview of
the S curve). :class:`SampledReference` evaluates the trajectory for a block of
samples in one vectorized call and answers the per-sample requests by lookup. The
times are formed exactly as :meth:`~gpcbench.trajectory.Trajectory.preview` forms
them (``t_k + dt·j`` with ``t_k = k·dt``), so the values are the trajectory's own
(to the last bit, up to numpy's vectorized sin/cos, which may round differently
from the scalar loop in the last ulp).

The block is recomputed inside whichever call first needs it (every ``chunk``
samples), so its cost stays in the step that asked for it rather than being
hidden before the run.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["SampledReference"]

Array = NDArray[np.float64]


class SampledReference:
    """A trajectory tabulated on the grid t_k = k·dt, block by block.

    Parameters
    ----------
    trajectory : Trajectory
        Any object with ``evaluate(t)`` and ``preview(t0, dt, n)`` (e.g.
        :class:`gpcbench.trajectory.SCurve`). Other attributes are forwarded to it.
    dt : float > 0
        Sample time [s]; only times ``k * dt`` (Python ``int * float``, as the
        loop computes them) are looked up, every other request is passed through.
    chunk : int >= 1, optional
        Samples per precomputed block (default 250: 5 s at 50 Hz).

    Notes
    -----
    Memory: one block holds ``chunk·(3 + N)·3`` floats (N the preview length),
    e.g. 0.3 MB for N = 50, whatever the length of the run.
    """

    trajectory: Any
    """The wrapped trajectory."""

    def __init__(self, trajectory: Any, dt: float, chunk: int = 250) -> None:
        if isinstance(trajectory, SampledReference):
            trajectory = trajectory.trajectory
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0 [s], got {dt!r}")
        if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
            raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
        self.trajectory = trajectory
        self.dt = dt
        self.chunk = chunk
        self._eval_start: int | None = None
        self._eval: tuple[Array, Array, Array] = (np.empty((0, 3)),) * 3
        self._prev_start: int | None = None
        self._prev_n = 0
        self._prev = np.empty((0, 0, 3))

    def __getattr__(self, name: str) -> Any:
        # Only called for attributes not found here: duration, total_time, start, ...
        if name == "trajectory":
            raise AttributeError(name)
        return getattr(self.trajectory, name)

    def _index(self, t) -> int | None:
        """Return the sample k with ``k * dt == t`` exactly, or None (arrays, off-grid times)."""
        if type(t) is not float:
            if isinstance(t, np.floating) and np.ndim(t) == 0:
                t = float(t)
            else:
                return None
        if not math.isfinite(t):
            return None
        k = round(t / self.dt)
        return k if k * self.dt == t else None

    def evaluate(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """Pose, velocity and acceleration at ``t``, as ``trajectory.evaluate(t)``.

        A grid time is a lookup (fresh (3,) arrays); anything else is passed through.
        """
        k = self._index(t)
        if k is None:
            return self.trajectory.evaluate(t)
        start = self._eval_start
        if start is None or not (start <= k < start + self.chunk):
            times = np.arange(k, k + self.chunk) * self.dt
            pos, vel, acc = self.trajectory.evaluate(times)
            self._eval = (np.asarray(pos, dtype=float), np.asarray(vel, dtype=float),
                          np.asarray(acc, dtype=float))
            self._eval_start = start = k
        i = k - start
        pos, vel, acc = self._eval
        return pos[i].copy(), vel[i].copy(), acc[i].copy()

    def preview(self, t0: float, dt: float, n: int) -> Array:
        """Positions at ``t0 + dt, ..., t0 + n dt``, as ``trajectory.preview(t0, dt, n)``.

        A grid time with this sample time is a lookup (a fresh (n, 3) array).
        """
        k = self._index(t0)
        if (k is None or dt != self.dt or isinstance(n, bool)
                or not isinstance(n, int | np.integer) or n < 1):
            return self.trajectory.preview(t0, dt, n)
        start = self._prev_start
        if start is None or n != self._prev_n or not (start <= k < start + self.chunk):
            # The same float operations as Trajectory.preview: t0 + dt * [1..n].
            t_k = np.arange(k, k + self.chunk)[:, None] * self.dt
            times = t_k + self.dt * np.arange(1, int(n) + 1)[None, :]
            pos = self.trajectory.evaluate(times.reshape(-1))[0]
            self._prev = np.asarray(pos, dtype=float).reshape(self.chunk, int(n), 3)
            self._prev_start = start = k
            self._prev_n = int(n)
        return self._prev[k - start].copy()
