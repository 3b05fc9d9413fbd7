"""Normalised progress of a planned trajectory against the minimum-energy polynomials.

The planner (:mod:`gpcbench.planning`) makes a double integrator follow 3s² − 2s³ and a
triple integrator 10s³ − 15s⁴ + 6s⁵ (s = t / T); the plan summary and the figures compare
a plan with these.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["progress", "reference_progress"]

Array = NDArray[np.float64]


def reference_progress(s: ArrayLike, order: int) -> Array:
    """Normalised minimum-energy progress of an order-k integrator chain.

    Parameters
    ----------
    s : array_like
        Normalised time t / T, clipped to [0, 1].
    order : {2, 3}
        Model order k.

    Returns
    -------
    ndarray
        3s² − 2s³ (k = 2: minimum ∫u² of a double integrator between rest states) or
        10s³ − 15s⁴ + 6s⁵ (k = 3: minimum ∫u̇² of a triple integrator).

    Examples
    --------
    >>> reference_progress([0.0, 0.5, 1.0], 2).tolist()
    [0.0, 0.5, 1.0]
    """
    x: Array = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    if order == 2:
        return x * x * (3.0 - 2.0 * x)
    if order == 3:
        return x**3 * (10.0 + x * (-15.0 + 6.0 * x))
    raise ValueError(f"order must be 2 or 3, got {order!r}")


def progress(pos: ArrayLike, start: ArrayLike, end: ArrayLike) -> Array:
    """Normalised progress along the straight line from `start` to `end`.

    Parameters
    ----------
    pos : (m, d) array_like
        Positions (e.g. the x, z columns [m], or ψ as a (m, 1) column [rad]).
    start, end : (d,) array_like
        Start and end.

    Returns
    -------
    (m,) ndarray
        ``(pos − start)·(end − start) / |end − start|²``: 0 at the start, 1 at the end. NaN
        when start and end coincide (closer than 1e-12).
    """
    p = np.atleast_2d(np.asarray(pos, dtype=float))
    a = np.asarray(start, dtype=float).reshape(-1)
    d = np.asarray(end, dtype=float).reshape(-1) - a
    den = float(d @ d)
    if den < 1e-24:
        return np.full(p.shape[0], np.nan)
    return np.asarray((p - a) @ d / den, dtype=float)
