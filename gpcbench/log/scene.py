"""The Sliding Star as Foxglove 3D-panel messages (pure: plain dicts from arrays).

The robot moves in the vertical x–z plane with z up. Foxglove's 3D panel is a right-handed
3D world, so a robot point (x, z) is drawn at (x, 0, z) and the panel looks along +y at the
x–z plane (``configs/foxglove/layout.json``).

The functions return JSON-ready dicts shaped like Foxglove's published JSON schemas
(``foxglove.FrameTransform`` and ``foxglove.SceneUpdate``, every required field present);
:mod:`gpcbench.log.topics` names them ``/tf`` and ``/robot/scene``, and
:mod:`gpcbench.log.foxglove_schemas` holds their JSON Schemas. Nothing here does I/O.

The two messages of every step (the transform and the moving part of the scene) are also
given as their flat numbers and shape (``*_numbers``, ``*_shape``), from which
:class:`gpcbench.log.encoding.MessageTemplates` encodes them without walking ~200 dict
entries through the JSON encoder (the scene is the largest message of a step); the template
is generated from the same shape that makes the dict form, so the two forms cannot drift
apart (:func:`frame_transform_json`, :func:`dynamic_scene_json`).

Frames: ``world`` (fixed; guides, workspace, reference path, carriages) and ``platform``
(moves with the platform; ``/tf`` publishes world → platform every step). Entities with the
same ``id`` on ``/robot/scene`` replace each other, so the per-step entities (``carriages``,
``ref_now``) keep a zero lifetime ("until replaced") and never pile up.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gpcbench.log.encoding import MessageTemplates

WORLD_FRAME = "world"
PLATFORM_FRAME = "platform"

LINE_STRIP = 0
LINE_LOOP = 1
LINE_LIST = 2

#: Half-width of the square workspace |x|, |z| <= 0.12 m drawn by :func:`static_scene`.
WORKSPACE_HALF_WIDTH = 0.12

_GUIDE_COLOR = (0.55, 0.55, 0.55, 1.0)
_WORKSPACE_COLOR = (0.25, 0.55, 1.0, 0.8)
_REFERENCE_COLOR = (0.2, 0.8, 1.0, 0.9)
_PLATFORM_COLOR = (1.0, 0.6, 0.1, 1.0)
_OBSTACLE_COLOR = (1.0, 0.25, 0.2, 1.0)
_REF_NOW_COLOR = (1.0, 1.0, 1.0, 1.0)
_NAN_FORCE_COLOR = (0.5, 0.5, 0.5, 1.0)


def platform_rotation(psi: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of the platform orientation in the world frame.

    Parameters
    ----------
    psi : float
        Platform rotation [rad], counterclockwise from +x toward +z.

    Returns
    -------
    (x, y, z, w) : tuple of float
        Unit quaternion of a rotation by ``-psi`` about +y.

    Notes
    -----
    With z up and the panel looking along +y, a rotation from +x toward +z is a rotation by
    −ψ about +y, so q = (0, −sin(ψ/2), 0, cos(ψ/2)); it maps the platform's local +x axis to
    (cos ψ, 0, sin ψ).
    """
    half = 0.5 * float(psi)
    return (0.0, -math.sin(half), 0.0, math.cos(half))


def frame_transform_shape(sec: Any, nsec: Any, x: Any, z: Any, qx: Any, qy: Any, qz: Any,
                          qw: Any) -> dict:
    """Return ``/tf`` from its numbers (:func:`frame_transform_numbers`), or placeholders.

    The one definition of the message; :class:`~gpcbench.log.encoding.MessageTemplates`
    calls it with placeholders to make its template.
    """
    return {
        "timestamp": {"sec": sec, "nsec": nsec},
        "parent_frame_id": WORLD_FRAME,
        "child_frame_id": PLATFORM_FRAME,
        "translation": {"x": x, "y": 0.0, "z": z},
        "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
    }


#: Numbers of one ``/tf`` message (:func:`frame_transform_numbers`).
FRAME_TRANSFORM_NUMBERS = 8


def frame_transform_numbers(t_ns: int, x: float, z: float, psi: float) -> tuple:
    """Return the numbers of :func:`frame_transform`, flat, for :func:`frame_transform_shape`."""
    return (*_stamp(t_ns), float(x), float(z), *platform_rotation(psi))


def frame_transform(t_ns: int, x: float, z: float, psi: float) -> dict:
    """``foxglove.FrameTransform`` world → platform at one instant.

    Parameters
    ----------
    t_ns : int >= 0
        Simulated time [ns].
    x, z : float
        Platform centre [m] in the robot's plane.
    psi : float
        Platform rotation [rad], counterclockwise from +x toward +z.

    Returns
    -------
    dict
        JSON-ready message (see :func:`platform_rotation` for the rotation).

    Examples
    --------
    >>> frame_transform(1_500_000_000, 0.01, 0.02, 0.0)["timestamp"]
    {'sec': 1, 'nsec': 500000000}
    """
    return frame_transform_shape(*frame_transform_numbers(t_ns, x, z, psi))


def frame_transform_json(t_ns: int, x: float, z: float, psi: float) -> bytes:
    """Return :func:`frame_transform` encoded, from its template (same bytes as encoding it).

    Parameters
    ----------
    t_ns, x, z, psi
        As for :func:`frame_transform`.

    Returns
    -------
    bytes
        ``encode_message(frame_transform(t_ns, x, z, psi))``.

    Examples
    --------
    >>> frame_transform_json(0, 0.0, 0.0, 0.0)[:40]
    b'{"timestamp":{"sec":0,"nsec":0},"parent_'
    """
    return _FRAME_TRANSFORM.format(frame_transform_numbers(t_ns, x, z, psi))[0]


def static_scene(
    t_ns: int,
    a: float,
    b: float,
    arm_length: float,
    stroke: float,
    reference_xz,
    *,
    workspace: float = WORKSPACE_HALF_WIDTH,
    hub_size: float = 0.08,
    obstacles=(),
) -> dict:
    """``foxglove.SceneUpdate`` with the parts of the scene that never change.

    Parameters
    ----------
    t_ns : int >= 0
        Simulated time [ns] (normally 0).
    a, b : float > 0
        Half-distances of the vertical guides (x = ±a) and horizontal guides (z = ±b) [m].
    arm_length : float > 0
        Platform arm length, centre to tip [m].
    stroke : float > 0
        Carriage stroke: each guide is drawn over ±stroke along its direction [m].
    reference_xz : (n, 2) array_like
        Whole reference path (x, z) [m], drawn as one line strip.
    workspace : float > 0, optional
        Half-width of the square workspace outline [m].
    hub_size : float > 0, optional
        Edge of the cube drawn at the platform centre [m].
    obstacles : sequence of (m, 2) array_like, optional
        Outlines (x, z) [m] of planning obstacles, drawn as closed red loops (entity
        ``obstacles``, frame ``world``; none by default).

    Returns
    -------
    dict
        Entities ``guides``, ``workspace``, ``reference`` (frame ``world``) and ``platform``
        (frame ``platform``, frame-locked: it follows ``/tf`` without being re-sent).
    """
    path = np.asarray(reference_xz, dtype=float)
    if path.ndim != 2 or path.shape[1] != 2:
        raise ValueError(f"reference_xz must have shape (n, 2), got {path.shape}")
    a, b, s, w, arm = float(a), float(b), float(stroke), float(workspace), float(arm_length)
    guides = [(-a, -s), (-a, s), (a, -s), (a, s), (-s, b), (s, b), (-s, -b), (s, -b)]
    box = [(-w, -w), (w, -w), (w, w), (-w, w)]
    time = _time(t_ns)
    # The arms are drawn in the platform's local frame: ±arm along local x and local z.
    arms = [
        {"x": -arm, "y": 0.0, "z": 0.0},
        {"x": arm, "y": 0.0, "z": 0.0},
        {"x": 0.0, "y": 0.0, "z": -arm},
        {"x": 0.0, "y": 0.0, "z": arm},
    ]
    return {
        "deletions": [],
        "entities": [
            _entity(
                time, "guides", WORLD_FRAME, lines=[_line(LINE_LIST, _points(guides), _GUIDE_COLOR)]
            ),
            _entity(
                time,
                "workspace",
                WORLD_FRAME,
                lines=[_line(LINE_LOOP, _points(box), _WORKSPACE_COLOR)],
            ),
            _entity(
                time,
                "reference",
                WORLD_FRAME,
                lines=[_line(LINE_STRIP, _points(path.tolist()), _REFERENCE_COLOR)],
            ),
            *([_entity(time, "obstacles", WORLD_FRAME, lines=[
                _line(LINE_LOOP, _points(np.asarray(o, dtype=float).tolist()), _OBSTACLE_COLOR, thickness=3.0)
                for o in obstacles])] if len(obstacles) else []),
            _entity(
                time,
                "platform",
                PLATFORM_FRAME,
                frame_locked=True,
                cubes=[_box(0.0, 0.0, float(hub_size), _PLATFORM_COLOR)],
                lines=[_line(LINE_LIST, arms, _PLATFORM_COLOR, thickness=4.0)],
            ),
        ],
    }


def carriage_positions(q, a: float, b: float) -> np.ndarray:
    """Carriage positions (x, z) of the four drives.

    Parameters
    ----------
    q : (4,) array_like
        Drive positions along their guides [m].
    a, b : float
        Half-distances of the vertical and horizontal guides [m].

    Returns
    -------
    (4, 2) ndarray
        Drive 1 at (−a, q1), drive 2 at (+a, q2), drive 3 at (q3, +b), drive 4 at (q4, −b).
    """
    return np.array(_carriage_xz(q, a, b), dtype=float)


def _carriage_xz(q, a: float, b: float) -> list[tuple[float, float]]:
    q1, q2, q3, q4 = _floats(q, 4, "q")
    a, b = float(a), float(b)
    return [(-a, q1), (a, q2), (q3, b), (q4, -b)]


def _floats(values, n: int, name: str) -> list[float]:
    # Plain Python floats: cheaper than numpy round trips for a handful of numbers per step.
    out = values.tolist() if isinstance(values, np.ndarray) else [*map(float, values)]
    if len(out) != n:
        raise ValueError(f"{name} must have {n} elements, got {len(out)}")
    return out


def force_color(force: float, max_force: float) -> tuple[float, float, float, float]:
    """RGBA from green (no force) to red (|force| >= max_force); grey for a non-finite force."""
    if not max_force > 0:
        raise ValueError(f"max_force must be > 0, got {max_force}")
    return _ratio_color(abs(float(force)) / float(max_force))


def _ratio_color(ratio: float) -> tuple[float, float, float, float]:
    if ratio >= 1.0:
        return (1.0, 0.0, 0.0, 1.0)
    if ratio >= 0.0:
        return (ratio, 1.0 - ratio, 0.0, 1.0)
    return _NAN_FORCE_COLOR  # NaN compares False both times


def dynamic_scene_shape(sec: Any, nsec: Any, carriage_size: Any, marker_size: Any,
                        *values: Any) -> dict:
    """Return the per-step scene from its numbers (:func:`dynamic_scene_numbers`), or placeholders.

    The one definition of the message. `values`: for each of the four carriages x, z, r, g,
    b, a, then the reference marker's x, z.
    """
    time = {"sec": sec, "nsec": nsec}
    cubes = [_box(values[i], values[i + 1], carriage_size, values[i + 2:i + 6])
             for i in range(0, 24, 6)]
    rx, rz = values[24:26]
    return {
        "deletions": [],
        "entities": [
            _entity(time, "carriages", WORLD_FRAME, cubes=cubes),
            _entity(
                time, "ref_now", WORLD_FRAME, spheres=[_box(rx, rz, marker_size, _REF_NOW_COLOR)]
            ),
        ],
    }


#: Numbers of one per-step ``/robot/scene`` message (:func:`dynamic_scene_numbers`).
DYNAMIC_SCENE_NUMBERS = 30


def dynamic_scene_numbers(t_ns: int, q, a: float, b: float, forces, max_force: float, ref_xz,
                          carriage_size: float = 0.04, marker_size: float = 0.015) -> tuple:
    """Return the numbers of :func:`dynamic_scene`, flat, for :func:`dynamic_scene_shape`."""
    # Written out for speed (it runs every sample): the carriages' x, z, colour, then ref_xz.
    if not max_force > 0:
        raise ValueError(f"max_force must be > 0, got {max_force}")
    q1, q2, q3, q4 = _floats(q, 4, "q")
    f1, f2, f3, f4 = _floats(forces, 4, "forces")
    rx, rz = _floats(ref_xz, 2, "ref_xz")
    a, b, scale = float(a), float(b), float(max_force)
    # The carriages at (-a, q1), (a, q2), (q3, b), (q4, -b), as _carriage_xz places them.
    return (*_stamp(t_ns), float(carriage_size), float(marker_size),
            -a, q1, *_ratio_color(abs(f1) / scale), a, q2, *_ratio_color(abs(f2) / scale),
            q3, b, *_ratio_color(abs(f3) / scale), q4, -b, *_ratio_color(abs(f4) / scale), rx, rz)


def dynamic_scene(
    t_ns: int,
    q,
    a: float,
    b: float,
    forces,
    max_force: float,
    ref_xz,
    *,
    carriage_size: float = 0.04,
    marker_size: float = 0.015,
) -> dict:
    """``foxglove.SceneUpdate`` with the parts that change every step.

    Parameters
    ----------
    t_ns : int >= 0
        Simulated time [ns].
    q : (4,) array_like
        Drive (carriage) positions [m].
    a, b : float
        Half-distances of the vertical and horizontal guides [m].
    forces : (4,) array_like
        Applied drive forces [N]; each carriage is coloured by |force| / max_force.
    max_force : float > 0
        Force drawn fully red [N].
    ref_xz : (2,) array_like
        Current reference position (x, z) [m].
    carriage_size, marker_size : float > 0, optional
        Carriage cube edge and reference sphere diameter [m].

    Returns
    -------
    dict
        Entities ``carriages`` (4 cubes) and ``ref_now`` (a sphere), frame ``world``. They
        replace the previous step's entities with the same ids.

    Examples
    --------
    >>> update = dynamic_scene(0, [0.0] * 4, 0.35, 0.35, [0.0] * 4, 160.0, [0.0, 0.0])
    >>> [e["id"] for e in update["entities"]]
    ['carriages', 'ref_now']
    """
    return dynamic_scene_shape(*dynamic_scene_numbers(
        t_ns, q, a, b, forces, max_force, ref_xz, carriage_size, marker_size))


def dynamic_scene_json(
    t_ns: int,
    q,
    a: float,
    b: float,
    forces,
    max_force: float,
    ref_xz,
    *,
    carriage_size: float = 0.04,
    marker_size: float = 0.015,
) -> bytes:
    """Return :func:`dynamic_scene` encoded, from its template (same bytes as encoding it).

    Parameters
    ----------
    t_ns, q, a, b, forces, max_force, ref_xz, carriage_size, marker_size
        As for :func:`dynamic_scene`.

    Returns
    -------
    bytes
        ``encode_message(dynamic_scene(...))`` with the same arguments; only its 30 numbers
        are formatted per call.
    """
    return _DYNAMIC_SCENE.format(dynamic_scene_numbers(
        t_ns, q, a, b, forces, max_force, ref_xz, carriage_size, marker_size))[0]


def _stamp(t_ns: int) -> tuple[int, int]:
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    if sec < 0:
        raise ValueError(f"t_ns must be >= 0, got {t_ns}")
    return sec, nsec


def _time(t_ns: int) -> dict:
    sec, nsec = _stamp(t_ns)
    return {"sec": sec, "nsec": nsec}


def _color(rgba: tuple[float, float, float, float]) -> dict:
    r, g, b, a = rgba
    return {"r": r, "g": g, "b": b, "a": a}


def _points(xz) -> list[dict]:
    return [{"x": x, "y": 0.0, "z": z} for x, z in xz]


def _identity_pose() -> dict:
    return {
        "position": {"x": 0.0, "y": 0.0, "z": 0.0},
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
    }


def _box(x: Any, z: Any, size: Any, rgba) -> dict:
    # Cube and sphere primitives share this shape (pose, size, color).
    return {
        "pose": {
            "position": {"x": x, "y": 0.0, "z": z},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        },
        "size": {"x": size, "y": size, "z": size},
        "color": _color(rgba),
    }


def _line(kind: int, points: list[dict], rgba, *, thickness: float = 2.0) -> dict:
    # Thickness in screen pixels, so the lines stay visible at any zoom.
    return {
        "type": kind,
        "pose": _identity_pose(),
        "thickness": thickness,
        "scale_invariant": True,
        "points": points,
        "color": _color(rgba),
        "colors": [],
        "indices": [],
    }


def _entity(
    time: dict,
    entity_id: str,
    frame_id: str,
    *,
    frame_locked: bool = False,
    cubes=(),
    spheres=(),
    lines=(),
) -> dict:
    return {
        "timestamp": time,
        "frame_id": frame_id,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame_locked,
        "metadata": [],
        "arrows": [],
        "cubes": list(cubes),
        "spheres": list(spheres),
        "cylinders": [],
        "lines": list(lines),
        "triangles": [],
        "texts": [],
        "models": [],
    }


#: The templates of the two per-step messages, made once from their builders.
_FRAME_TRANSFORM = MessageTemplates([(frame_transform_shape, FRAME_TRANSFORM_NUMBERS)])
_DYNAMIC_SCENE = MessageTemplates([(dynamic_scene_shape, DYNAMIC_SCENE_NUMBERS)])
