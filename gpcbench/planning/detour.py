"""The first linearization of the obstacle rows: detour sides and the pushed-out straight line.

Sequential convex programming needs a previous plan to linearize the obstacles about; the
first solve has none. The straight line from start to end is a poor one: its samples in
front of an obstacle give half-planes facing back along the line and those behind it
half-planes facing forward, so the new plan would have to stop in front of the obstacle and
jump past it in one sample (the first solve is then infeasible although a detour exists).
This module gives the first solve a guess that already goes around:

- :func:`detour_sides` groups obstacles whose gap is narrower than the footprint needs
  (2 (footprint + clearance)): the path cannot pass between them, so a group is passed on
  one side. The side is the one on which the group reaches less far from the straight line
  (the shorter detour), unless that detour leaves the workspace;
- :func:`push_out` moves every sample of the straight line that is too close to an obstacle
  along its group's side until it is `margin` clear.

The half-planes about the pushed line face sideways, so the first solve is a detour; later
solves linearize about the previous plan as before (:mod:`~gpcbench.planning.constraints`).

The module takes arrays and plain parameters (no config, I/O or plotting).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array
from gpcbench.planning.obstacles import Obstacle

__all__ = ["detour_sides", "first_guess", "gap", "push_out"]

Array = NDArray[np.float64]

#: Directions of the support-function search of :func:`gap` (0.25 degree apart).
_DIRECTIONS = 1440
#: Bisection steps of :func:`push_out` (the offset to 1e-9 of its bracket).
_BISECTIONS = 32


def gap(a: Obstacle, b: Obstacle) -> float:
    """Distance between two convex obstacles [m] (0 when they overlap).

    The largest ``min_{q ∈ b} n·q − max_{p ∈ a} n·p`` over unit directions n (a separating
    strip's width), searched on 1440 directions: below the true distance by at most
    size · (1 − cos 0.125°) ≈ 2.4e-6 · size.

    Examples
    --------
    >>> from gpcbench.planning.obstacles import Box, Circle
    >>> round(gap(Circle((0.0, 0.0), 0.01), Box((0.05, 0.0), (0.02, 0.02))), 6)
    0.03
    """
    t = np.linspace(0.0, 2.0 * np.pi, _DIRECTIONS, endpoint=False)
    n = np.column_stack([np.cos(t), np.sin(t)])
    width = -b.support(-n) - a.support(n)
    return float(max(width.max(), 0.0))


def _groups(obstacles: Sequence[Obstacle], margin: float) -> list[list[int]]:
    """Obstacles joined (transitively) when the footprint cannot pass between them."""
    parent = list(range(len(obstacles)))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for i in range(len(obstacles)):
        for j in range(i + 1, len(obstacles)):
            if gap(obstacles[i], obstacles[j]) < 2.0 * margin:
                parent[root(j)] = root(i)
    groups: dict[int, list[int]] = {}
    for i in range(len(obstacles)):
        groups.setdefault(root(i), []).append(i)
    return list(groups.values())


def push_out(obstacles: Sequence[Obstacle], points: ArrayLike, sides: ArrayLike, margin: ArrayLike,
             passes: int = 3) -> Array:
    """Move points along their obstacles' detour sides until each is `margin` clear of it.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        The obstacles.
    points : (m, 2) array_like
        Points [m], e.g. the straight line's samples.
    sides : (n_obstacles, 2) array_like
        Unit detour direction of every obstacle (:func:`detour_sides`).
    margin : float or (m,) array_like
        Required distance of each point from every obstacle [m].
    passes : int, optional
        Sweeps over the obstacles (a push away from one can bring a point near the next of
        its group; default 3).

    Returns
    -------
    (m, 2) ndarray
        The points, those closer than `margin` to obstacle k moved by the least t >= 0 along
        ``sides[k]`` that makes them `margin` clear of it (to 1e-9 of the bracket).

    Examples
    --------
    >>> from gpcbench.planning.obstacles import Circle
    >>> push_out([Circle((0.0, 0.0), 0.01)], [[0.0, 0.0], [0.1, 0.0]], [[0.0, 1.0]], 0.005).round(9).tolist()
    [[0.0, 0.015], [0.1, 0.0]]
    """
    p = check_array("points", points, (None, 2)).copy()
    s = check_array("sides", sides, (len(obstacles), 2))
    m = np.broadcast_to(np.asarray(margin, dtype=float), (p.shape[0],))
    for _ in range(passes):
        moved = False
        for k, ob in enumerate(obstacles):
            near = ob.distance(p) < m
            if not near.any():
                continue
            moved = True
            q, mk = p[near], m[near]
            # Beyond the support line in direction s_k by the margin the point is clear.
            lo = np.zeros(q.shape[0])
            hi = np.maximum(ob.support(s[k][None])[0] - q @ s[k], 0.0) + mk + 1e-9
            for _ in range(_BISECTIONS):
                mid = 0.5 * (lo + hi)
                clear = ob.distance(q + mid[:, None] * s[k]) >= mk
                hi = np.where(clear, mid, hi)
                lo = np.where(clear, lo, mid)
            p[near] = q + hi[:, None] * s[k]
        if not moved:
            break
    return p


def detour_sides(obstacles: Sequence[Obstacle], start: ArrayLike, end: ArrayLike, margin: float,
                 workspace: ArrayLike | None = None) -> tuple[Array, list[int] | None]:
    """Detour side of every obstacle for the first linearization.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        The obstacles.
    start, end : (2,) array_like
        Start and end of the straight line (x, z) [m].
    margin : float
        Footprint + clearance [m].
    workspace : (2,) array_like, optional
        Half-widths of x and z [m]; a side whose pushed line leaves them is taken only when
        the other side leaves them further.

    Returns
    -------
    sides : (n_obstacles, 2) ndarray
        Unit normal of the straight line on the side each obstacle is passed; the same for
        all obstacles of a group (:func:`gap` < 2 `margin`). A group is passed on the side it
        reaches less far into from the line, a workspace excess weighing first.
    wall : list of int or None
        A group that leaves no way at all (else None): some point of the line is pushed out
        of the workspace on both sides. The segment between the two pushed points lies in the
        group's obstacles inflated by `margin` (each push crosses one convex inflated obstacle)
        and spans the workspace box across the line, so it separates start from end.

    Examples
    --------
    >>> from gpcbench.planning.obstacles import Box, Circle
    >>> sides, wall = detour_sides([Circle((0.0, -0.005), 0.01)], [-0.1, 0.0], [0.1, 0.0], 0.02, [0.1, 0.1])
    >>> sides.tolist(), wall
    ([[-0.0, 1.0]], None)
    >>> detour_sides([Box((0.0, 0.0), (0.02, 0.5))], [-0.1, 0.0], [0.1, 0.0], 0.02, [0.12, 0.12])[1]
    [0]
    """
    a = check_array("start", start, (2,))
    b = check_array("end", end, (2,))
    d = b - a
    length = float(np.hypot(d[0], d[1]))
    perp = np.array([-d[1], d[0]]) / length if length > 1e-12 else np.array([0.0, 1.0])
    ws = None if workspace is None else check_array("workspace", workspace, (2,))
    line = a + np.linspace(0.0, 1.0, 101)[:, None] * d
    sides = np.empty((len(obstacles), 2))
    wall = None
    for group in _groups(obstacles, margin):
        members = [obstacles[k] for k in group]
        best: tuple[float, float] | None = None
        choice = perp
        outside = np.ones(line.shape[0], dtype=bool)
        for sign in (1.0, -1.0):
            n = sign * perp
            reach = max(float(ob.support(n[None])[0] - n @ a) for ob in members)
            excess = 0.0
            if ws is not None:
                pushed = push_out(members, line, np.tile(n, (len(members), 1)), margin)
                over = np.maximum(np.abs(pushed) - ws, 0.0).max(axis=1)
                outside &= over > 0.0
                excess = float(over.max())
            score = (excess, reach)
            if best is None or score < best:
                best, choice = score, n
        sides[group] = choice
        if ws is not None and outside.any() and wall is None:
            wall = group
    return sides, wall


def first_guess(y0: Array, y_end: Array, n: int, order: int, dt: float) -> tuple[Array, Array]:
    """Straight-line first guess of an n-sample plan and its bow between samples.

    The progress 3s² − 2s³ (``order`` 2) or 10s³ − 15s⁴ + 6s⁵ (3) along the straight line from
    `y0` to `y_end` (n+1, ny), and the bow |a| δ²/8 of that motion at every sample (n+1,) [m].
    """
    s = np.arange(n + 1) / n
    if order == 2:
        p, dd = s * s * (3.0 - 2.0 * s), 6.0 - 12.0 * s
    else:
        p, dd = s**3 * (10.0 + s * (-15.0 + 6.0 * s)), s * (60.0 + s * (-180.0 + 120.0 * s))
    d = y_end - y0
    acc = np.abs(dd) * float(np.linalg.norm(d[:2])) / (n * dt) ** 2
    return y0 + p[:, None] * d, acc * dt * dt / 8.0
