"""Convex obstacles in the x–z plane: distances, closest points and separating half-planes.

The planner (:mod:`gpcbench.planning.shrinking`) keeps the platform's footprint, a circle of
radius r around its centre, at least a clearance c away from every obstacle. For a convex
obstacle O with support function ``h(n) = max_{x ∈ O} n·x`` every half-plane
``n·p >= h(n) + r + c`` (‖n‖ = 1) keeps the whole footprint c away from O, whatever n is; the
planner picks n from the previous plan (sequential convex programming), so the half-plane
touches the inflated obstacle where the path came closest to it. Constraining both ends of a
sampled segment by the same half-plane keeps the whole straight segment in it (it is convex).

The module takes arrays and plain parameters (no config, I/O or plotting).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, check_real

__all__ = ["HUB_EDGE", "Box", "Circle", "Obstacle", "clearance", "segment_closest"]

Array = NDArray[np.float64]

#: Edge of the platform hub [m] (the square drawn at the platform centre); the default
#: footprint radius of the planner is its half-diagonal, HUB_EDGE / √2 = 56.6 mm.
HUB_EDGE = 0.08


class Obstacle(Protocol):
    """A closed convex set in the x–z plane (see :class:`Circle`, :class:`Box`)."""

    def distance(self, points: Array) -> Array:
        """Signed distance of (m, 2) points [m]: > 0 outside, <= 0 inside."""

    def project(self, points: Array) -> Array:
        """Closest obstacle point of each (m, 2) point outside; the point itself inside."""

    def support(self, normals: Array) -> Array:
        """h(n) = max over the obstacle of n·x for (m, 2) unit normals [m]."""

    def describe(self) -> str:
        """One line naming the obstacle, in mm and degrees."""

    @property
    def centre(self) -> Array:
        """(2,) centre [m]."""


def _points(points: ArrayLike) -> Array:
    return check_array("points", points, (None, 2))


@dataclass(frozen=True)
class Circle:
    """A disc: ``center`` (x, z) [m] and ``radius`` [m] > 0.

    Examples
    --------
    >>> c = Circle((0.0, 0.0), 0.02)
    >>> c.distance([[0.05, 0.0], [0.0, 0.01]]).round(6).tolist()
    [0.03, -0.01]
    """

    center: ArrayLike
    radius: float
    _c: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_c", check_array("center", self.center, (2,)).copy())
        object.__setattr__(self, "radius", check_real("radius", self.radius, lo=0.0, lo_open=True, unit="m"))

    def distance(self, points: ArrayLike) -> Array:
        """Signed distance [m] of (m, 2) points: > 0 outside, <= 0 inside."""
        p = _points(points)
        return np.asarray(np.hypot(p[:, 0] - self._c[0], p[:, 1] - self._c[1]) - self.radius, dtype=float)

    def project(self, points: ArrayLike) -> Array:
        """Closest point of the disc to each (m, 2) point (the point itself when inside)."""
        p = _points(points)
        d = p - self._c
        r = np.hypot(d[:, 0], d[:, 1])
        scale = np.where(r > self.radius, self.radius / np.maximum(r, 1e-300), 1.0)
        return np.asarray(self._c + d * scale[:, None], dtype=float)

    def support(self, normals: ArrayLike) -> Array:
        """Support function h(n) = n·c + radius of (m, 2) unit normals [m]."""
        n = _points(normals)
        return np.asarray(n @ self._c + self.radius, dtype=float)

    def describe(self) -> str:
        """``"circle at (0, 20) mm, radius 25 mm"``."""
        x, z = self._c * 1e3
        return f"circle at ({x:.4g}, {z:.4g}) mm, radius {self.radius * 1e3:.4g} mm"

    @property
    def centre(self) -> Array:
        """(2,) centre [m]."""
        return self._c.copy()


@dataclass(frozen=True)
class Box:
    """A rectangle in the x–z plane.

    ``center`` (x, z) [m], ``size`` (w, h) [m] > 0 along its own axes, rotated by ``angle``
    [rad] counter-clockwise (from +x toward +z).

    Examples
    --------
    >>> b = Box((0.0, 0.0), (0.04, 0.02), 0.0)
    >>> b.distance([[0.05, 0.0], [0.0, 0.0], [0.05, 0.05]]).round(6).tolist()
    [0.03, -0.01, 0.05]
    """

    center: ArrayLike
    size: ArrayLike
    angle: float = 0.0
    _c: Array = field(init=False, repr=False)
    _h: Array = field(init=False, repr=False)
    _R: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_c", check_array("center", self.center, (2,)).copy())
        size = check_array("size", self.size, (2,))
        if not (size > 0).all():
            raise ValueError(f"size: expected (w, h) > 0 [m], got {size.tolist()}")
        object.__setattr__(self, "_h", 0.5 * size)
        a = check_real("angle", self.angle, unit="rad")
        object.__setattr__(self, "_R", np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]))

    def _local(self, points: ArrayLike) -> Array:
        return np.asarray((_points(points) - self._c) @ self._R, dtype=float)

    def distance(self, points: ArrayLike) -> Array:
        """Signed distance [m] of (m, 2) points: > 0 outside, <= 0 inside."""
        q = np.abs(self._local(points)) - self._h
        outside = np.hypot(np.maximum(q[:, 0], 0.0), np.maximum(q[:, 1], 0.0))
        return np.asarray(outside + np.minimum(np.maximum(q[:, 0], q[:, 1]), 0.0), dtype=float)

    def project(self, points: ArrayLike) -> Array:
        """Closest point of the rectangle to each (m, 2) point (the point itself when inside)."""
        q = np.clip(self._local(points), -self._h, self._h)
        return np.asarray(self._c + q @ self._R.T, dtype=float)

    def support(self, normals: ArrayLike) -> Array:
        """Support function h(n) = n·c + Σ |n·axis_k| half_k of (m, 2) unit normals [m]."""
        n = _points(normals)
        return np.asarray(n @ self._c + np.abs(n @ self._R) @ self._h, dtype=float)

    def corners(self) -> Array:
        """(4, 2) corners [m], counter-clockwise."""
        s = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
        return np.asarray(self._c + (s * self._h) @ self._R.T, dtype=float)

    def describe(self) -> str:
        """``"box at (0, 20) mm, 40 x 20 mm, 30 deg"``."""
        x, z = self._c * 1e3
        w, h = 2e3 * self._h
        return (f"box at ({x:.4g}, {z:.4g}) mm, {w:.4g} x {h:.4g} mm, "
                f"{math.degrees(float(self.angle)):.4g} deg")

    @property
    def centre(self) -> Array:
        """(2,) centre [m]."""
        return self._c.copy()


def segment_closest(obstacle: Obstacle, a: ArrayLike, b: ArrayLike, iterations: int = 40,
                    grid: int = 17) -> tuple[Array, Array]:
    """Point of each segment [a_i, b_i] closest to a convex obstacle, and its signed distance.

    Parameters
    ----------
    obstacle : Obstacle
        A convex obstacle.
    a, b : (m, 2) array_like
        Segment ends [m].
    iterations : int, optional
        Ternary-search steps on the (convex) distance along each segment, after the grid
        (default 40: the parameter to 1e-7 of the segment).
    grid : int >= 2, optional
        Points of the coarse grid along each segment (default 17).

    Returns
    -------
    point : (m, 2) ndarray
        The closest point of each segment [m].
    distance : (m,) ndarray
        Its signed distance to the obstacle [m] (<= 0: the segment enters it).

    Examples
    --------
    >>> p, d = segment_closest(Circle((0.0, 0.0), 0.01), [[-0.1, 0.02]], [[0.1, 0.02]])
    >>> p.round(6).tolist(), d.round(6).tolist()
    ([[0.0, 0.02]], [0.01])
    """
    A, B = _points(a), _points(b)
    if A.shape != B.shape:
        raise ValueError(f"a and b: expected the same shape, got {A.shape} and {B.shape}")
    if isinstance(obstacle, Circle):
        return _circle_closest(obstacle, A, B)
    if isinstance(obstacle, Box):
        point, dist = _box_closest(obstacle, A, B)
        enter = dist <= 0.0  # the segment enters the box: the deepest point by the search below
        if enter.any():
            point[enter], dist[enter] = _search(obstacle, A[enter], B[enter], iterations, grid)
        return point, dist
    return _search(obstacle, A, B, iterations, grid)


def _circle_closest(c: Circle, A: Array, B: Array) -> tuple[Array, Array]:
    """Exact: the centre projected on each segment (clamped to it)."""
    D = B - A
    dd = np.einsum("ij,ij->i", D, D)
    t = np.clip(np.einsum("ij,ij->i", c.centre - A, D) / np.where(dd > 0.0, dd, 1.0), 0.0, 1.0)
    p = A + t[:, None] * D
    return p, c.distance(p)


def _box_closest(box: Box, A: Array, B: Array) -> tuple[Array, Array]:
    """Exact for segments that miss the box: the nearest of the two ends and the corners' projections.

    Between a segment and a convex polygon that do not meet, the closest pair has a vertex of
    one of them. Segments that enter the box (clipped against its slabs in its own axes) get
    distance 0 here and are searched by the caller.
    """
    D = B - A
    dd = np.einsum("ij,ij->i", D, D)
    safe = np.where(dd > 0.0, dd, 1.0)
    cands = [A, B]
    for corner in box.corners():
        t = np.clip(np.einsum("ij,ij->i", corner - A, D) / safe, 0.0, 1.0)
        cands.append(A + t[:, None] * D)
    pts = np.stack(cands)  # (6, m, 2)
    dist = np.stack([box.distance(q) for q in pts])
    j = np.argmin(dist, axis=0)
    m = np.arange(A.shape[0])
    point, best = pts[j, m].copy(), dist[j, m].copy()
    # Liang-Barsky: the parameter interval of the segment inside both slabs |q_k| <= h_k.
    qa, qd = box._local(A), (D @ box._R)
    lo, hi = np.zeros(A.shape[0]), np.ones(A.shape[0])
    for k in range(2):
        h = box._h[k]
        flat = np.abs(qd[:, k]) < 1e-300
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-h - qa[:, k]) / qd[:, k]
            t2 = (h - qa[:, k]) / qd[:, k]
        lo = np.where(flat, np.where(np.abs(qa[:, k]) <= h, lo, 2.0), np.maximum(lo, np.minimum(t1, t2)))
        hi = np.where(flat, hi, np.minimum(hi, np.maximum(t1, t2)))
    best[lo <= hi] = np.minimum(best[lo <= hi], 0.0)
    return point, best


def _search(obstacle: Obstacle, A: Array, B: Array, iterations: int, grid: int) -> tuple[Array, Array]:
    """Grid, then a ternary search of the signed distance (convex along a segment)."""
    D = B - A
    m = A.shape[0]

    def f(s: Array) -> Array:
        """Distances at the parameters s (k, m): one obstacle call for all k·m points."""
        return obstacle.distance((A + s[:, :, None] * D).reshape(-1, 2)).reshape(s.shape)

    # Coarse grid, then a ternary search on the bracket of the best grid point (the signed
    # distance of a convex set is convex along a segment).
    grid_s = np.linspace(0.0, 1.0, grid)
    vals = f(np.repeat(grid_s[:, None], m, axis=1))
    j = np.argmin(vals, axis=0)
    lo, hi = grid_s[np.maximum(j - 1, 0)], grid_s[np.minimum(j + 1, grid - 1)]
    for _ in range(iterations):
        x1, x2 = lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0
        probe = f(np.stack([x1, x2]))
        left = probe[0] < probe[1]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
    s_best = 0.5 * (lo + hi)
    best = f(s_best[None, :])[0]
    return np.asarray(A + s_best[:, None] * D, dtype=float), np.asarray(best, dtype=float)


def clearance(obstacles: Sequence[Obstacle], points: ArrayLike,
              footprint: float = 0.0) -> tuple[Array, NDArray[np.intp]]:
    """Clearance of a footprint circle around each point from the nearest obstacle.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        At least one obstacle.
    points : (m, 2) array_like
        Footprint centres [m].
    footprint : float >= 0, optional
        Footprint radius [m].

    Returns
    -------
    clearance : (m,) ndarray
        ``min_k distance_k(p) − footprint`` [m] (< 0: the footprint overlaps an obstacle).
    nearest : (m,) ndarray of int
        Index of the nearest obstacle of each point.

    Examples
    --------
    >>> c, k = clearance([Circle((0.0, 0.0), 0.01), Circle((0.1, 0.0), 0.01)], [[0.08, 0.0]], 0.005)
    >>> c.round(6).tolist(), k.tolist()
    ([0.005], [1])
    """
    if not obstacles:
        raise ValueError("obstacles: expected at least one obstacle")
    r = check_real("footprint", footprint, lo=0.0, unit="m")
    p = _points(points)
    d = np.stack([ob.distance(p) for ob in obstacles])
    k = np.argmin(d, axis=0)
    return np.asarray(d[k, np.arange(d.shape[1])] - r, dtype=float), np.asarray(k, dtype=np.intp)
