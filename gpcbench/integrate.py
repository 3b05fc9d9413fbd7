"""The one fixed-step integrator: classical RK4 on plain float lists.

Used by the plant (one sample of the true robot, :class:`gpcbench.plant.Plant`) and by
the trajectory planner (:mod:`gpcbench.planning`). The state is a flat list of floats
(the systems are so small that numpy's per-call overhead would dominate), and the input
of each step is given at its start, middle and end, so that a held, ramped or
exponentially settling input are all integrated by the same routine.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import TypeVar

__all__ = ["rk4"]

U = TypeVar("U")


def rk4(
    f: Callable[[list[float], U], Sequence[float]],
    state: Sequence[float],
    h: float,
    inputs: Iterable[tuple[U, U, U]],
) -> list[float]:
    """Integrate s' = f(s, u) by classical fourth-order Runge-Kutta steps of length h.

    Parameters
    ----------
    f : callable
        ``f(s, u) -> s'``: the right-hand side for the state list ``s`` and an input ``u``
        (any object ``f`` understands), returning a sequence of the same length.
    state : sequence of float
        Initial state.
    h : float
        Step length [s].
    inputs : iterable of (u_start, u_mid, u_end)
        One entry per step: the input at the step's start (stage 1), middle (stages 2
        and 3) and end (stage 4). Its length is the number of steps.

    Returns
    -------
    list of float
        The state after the last step.

    Examples
    --------
    >>> def f(s, u):
    ...     return [s[1], u]
    >>> y, v = rk4(f, [0.0, 0.0], 0.1, [(1.0, 1.0, 1.0)] * 10)  # y'' = 1 for 1 s
    >>> round(y, 12), round(v, 12)
    (0.5, 1.0)
    """
    h2 = 0.5 * h
    h6 = h / 6.0
    s = list(state)
    # zip without strict=True: f's result has the state's length by contract, and the
    # check would cost a quarter of the step (the plant calls this ~10^4 times a second).
    for u_start, u_mid, u_end in inputs:
        k1 = f(s, u_start)
        k2 = f([si + h2 * ki for si, ki in zip(s, k1)], u_mid)  # noqa: B905
        k3 = f([si + h2 * ki for si, ki in zip(s, k2)], u_mid)  # noqa: B905
        k4 = f([si + h * ki for si, ki in zip(s, k3)], u_end)  # noqa: B905
        s = [si + h6 * (a + 2.0 * (b + c) + d) for si, a, b, c, d in zip(s, k1, k2, k3, k4)]  # noqa: B905
    return s
