"""The Sliding Star as Foxglove 3D-panel messages (pure: plain dicts from arrays).

The robot moves in the vertical x–z plane with z up. Foxglove's 3D panel is a right-handed
3D world, so a robot point (x, z) is drawn at (x, 0, z) and the panel looks along +y at the
x–z plane (``configs/foxglove/layout.json``).

The functions return JSON-ready dicts shaped like Foxglove's published JSON schemas
(``foxglove.FrameTransform`` and ``foxglove.SceneUpdate``, every required field present);
:mod:`gpcbench.log.runlog` writes them to ``/tf`` and ``/robot/scene``. The JSON Schemas of those
two and of ``foxglove.Log`` are at the end of the module. Nothing here does I/O.

Frames: ``world`` (fixed; guides, workspace, reference path, carriages) and ``platform``
(moves with the platform; ``/tf`` publishes world → platform every step). Entities with the
same ``id`` on ``/robot/scene`` replace each other, so the per-step entities (``carriages``,
``ref_now``) keep a zero lifetime ("until replaced") and never pile up.
"""

from __future__ import annotations

import math

import numpy as np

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
    """
    qx, qy, qz, qw = platform_rotation(psi)
    return {
        "timestamp": _time(t_ns),
        "parent_frame_id": WORLD_FRAME,
        "child_frame_id": PLATFORM_FRAME,
        "translation": {"x": float(x), "y": 0.0, "z": float(z)},
        "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
    }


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
    out = [float(v) for v in values]
    if len(out) != n:
        raise ValueError(f"{name} must have {n} elements, got {len(out)}")
    return out


def force_color(force: float, max_force: float) -> tuple[float, float, float, float]:
    """RGBA from green (no force) to red (|force| >= max_force); grey for a non-finite force."""
    if not max_force > 0:
        raise ValueError(f"max_force must be > 0, got {max_force}")
    ratio = abs(float(force)) / float(max_force)
    if not math.isfinite(ratio):
        return _NAN_FORCE_COLOR
    ratio = min(ratio, 1.0)
    return (ratio, 1.0 - ratio, 0.0, 1.0)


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
    """
    time = _time(t_ns)
    cubes = [
        _box(x, z, carriage_size, force_color(f, max_force))
        for (x, z), f in zip(_carriage_xz(q, a, b), _floats(forces, 4, "forces"), strict=True)
    ]
    rx, rz = _floats(ref_xz, 2, "ref_xz")
    return {
        "deletions": [],
        "entities": [
            _entity(time, "carriages", WORLD_FRAME, cubes=cubes),
            _entity(
                time, "ref_now", WORLD_FRAME, spheres=[_box(rx, rz, marker_size, _REF_NOW_COLOR)]
            ),
        ],
    }


def _json_number(value: float) -> str:
    # What json.dumps writes for a float (float.__repr__), with null for NaN and ±inf as
    # gpcbench.log.runlog.encode_message does.
    return repr(value) if math.isfinite(value) else "null"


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
    """:func:`dynamic_scene` already encoded: the bytes of ``encode_message(dynamic_scene(...))``.

    The message has the same structure every step and only 26 numbers change, so it is
    formatted from a fixed template instead of walking ~200 dict entries through the JSON
    encoder (about 8x cheaper; it is the largest message of a step). The output is
    byte-identical to encoding :func:`dynamic_scene` (tests/test_fast_path.py).
    """
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    if sec < 0:
        raise ValueError(f"t_ns must be >= 0, got {t_ns}")
    stamp = f'{{"sec":{sec},"nsec":{nsec}}}'
    num = _json_number
    size_c = num(float(carriage_size))
    size_m = num(float(marker_size))
    cubes = []
    for (x, z), f in zip(_carriage_xz(q, a, b), _floats(forces, 4, "forces"), strict=True):
        r, g, bl, al = force_color(f, max_force)
        cubes.append(
            f'{{"pose":{{"position":{{"x":{num(x)},"y":0.0,"z":{num(z)}}},'
            f'"orientation":{{"x":0.0,"y":0.0,"z":0.0,"w":1.0}}}},'
            f'"size":{{"x":{size_c},"y":{size_c},"z":{size_c}}},'
            f'"color":{{"r":{num(r)},"g":{num(g)},"b":{num(bl)},"a":{num(al)}}}}}'
        )
    rx, rz = _floats(ref_xz, 2, "ref_xz")
    wr, wg, wb, wa = (num(c) for c in _REF_NOW_COLOR)
    sphere = (
        f'{{"pose":{{"position":{{"x":{num(rx)},"y":0.0,"z":{num(rz)}}},'
        f'"orientation":{{"x":0.0,"y":0.0,"z":0.0,"w":1.0}}}},'
        f'"size":{{"x":{size_m},"y":{size_m},"z":{size_m}}},'
        f'"color":{{"r":{wr},"g":{wg},"b":{wb},"a":{wa}}}}}'
    )
    empty = '"arrows":[],'
    tail = '"cylinders":[],"lines":[],"triangles":[],"texts":[],"models":[]'
    head = '"frame_id":"' + WORLD_FRAME + '",'
    meta = '"lifetime":{"sec":0,"nsec":0},"frame_locked":false,"metadata":[],'
    return (
        f'{{"deletions":[],"entities":['
        f'{{"timestamp":{stamp},{head}"id":"carriages",{meta}{empty}'
        f'"cubes":[{",".join(cubes)}],"spheres":[],{tail}}},'
        f'{{"timestamp":{stamp},{head}"id":"ref_now",{meta}{empty}'
        f'"cubes":[],"spheres":[{sphere}],{tail}}}]}}'
    ).encode()


def frame_transform_json(t_ns: int, x: float, z: float, psi: float) -> bytes:
    """:func:`frame_transform` already encoded (byte-identical to ``encode_message`` of it)."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    if sec < 0:
        raise ValueError(f"t_ns must be >= 0, got {t_ns}")
    qx, qy, qz, qw = platform_rotation(psi)
    num = _json_number
    return (
        f'{{"timestamp":{{"sec":{sec},"nsec":{nsec}}},"parent_frame_id":"{WORLD_FRAME}",'
        f'"child_frame_id":"{PLATFORM_FRAME}",'
        f'"translation":{{"x":{num(float(x))},"y":0.0,"z":{num(float(z))}}},'
        f'"rotation":{{"x":{num(qx)},"y":{num(qy)},"z":{num(qz)},"w":{num(qw)}}}}}'
    ).encode()


def _time(t_ns: int) -> dict:
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    if sec < 0:
        raise ValueError(f"t_ns must be >= 0, got {t_ns}")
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


def _box(x: float, z: float, size: float, rgba) -> dict:
    # Cube and sphere primitives share this shape (pose, size, color).
    return {
        "pose": {
            "position": {"x": float(x), "y": 0.0, "z": float(z)},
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


# --- JSON Schemas of the Foxglove messages -------------------------------------------------
# Transcribed from Foxglove's published JSON schemas (foxglove/foxglove-sdk,
# schemas/jsonschema/*.json): the same titles, fields, types, enums and required lists, with
# shorter descriptions. The recent optional provenance fields (message_id, lineage) are left
# out: no gpcbench message sets them.


def _s_object(title: str, properties: dict, description: str = "") -> dict:
    out = {"title": title, "type": "object", "properties": properties, "required": list(properties)}
    if description:
        out["description"] = description
    return out


def _s_time(title: str = "time") -> dict:
    # Both are {sec, nsec}; a duration's sec may be negative.
    sec = {"type": "integer", "minimum": 0} if title == "time" else {"type": "integer"}
    nsec = {"type": "integer", "minimum": 0, "maximum": 999_999_999}
    return {"type": "object", "title": title, "properties": {"sec": sec, "nsec": nsec}}


def _s_numbers(title: str, names: str) -> dict:
    return _s_object(title, {name: {"type": "number"} for name in names})


def _s_array(items: dict) -> dict:
    return {"type": "array", "items": items}


def _s_enum(title: str, values: dict[str, int]) -> dict:
    return {"title": title, "oneOf": [{"title": k, "const": v} for k, v in values.items()]}


_STRING = {"type": "string"}


def _s_vector3() -> dict:
    return _s_numbers("foxglove.Vector3", "xyz")


def _s_pose() -> dict:
    orientation = _s_numbers("foxglove.Quaternion", "xyzw")
    return _s_object("foxglove.Pose", {"position": _s_vector3(), "orientation": orientation})


def _s_color() -> dict:
    return _s_numbers("foxglove.Color", "rgba")


#: Primitive arrays of a SceneEntity: (type name, its fields in the published order).
_PRIMITIVES = {
    "arrows": ("Arrow", "pose shaft_length shaft_diameter head_length head_diameter color"),
    "cubes": ("Cube", "pose size color"),
    "spheres": ("Sphere", "pose size color"),
    "cylinders": ("Cylinder", "pose size bottom_scale top_scale color"),
    "lines": ("Line", "type pose thickness scale_invariant points color colors indices"),
    "triangles": ("TriangleList", "pose points color colors indices"),
    "texts": ("Text", "pose billboard font_size scale_invariant color text"),
    "models": ("Model", "pose scale color override_color url media_type data"),
}


def _primitive_field(name: str) -> dict:
    # Any field not named here is a number (lengths, diameters, scales, thickness, font size).
    if name == "pose":
        return _s_pose()
    if name in ("size", "scale"):
        return _s_vector3()
    if name == "color":
        return _s_color()
    if name == "colors":
        return _s_array(_s_color())
    if name == "points":
        return _s_array(_s_numbers("foxglove.Point3", "xyz"))
    if name == "indices":
        return _s_array({"type": "integer", "minimum": 0})
    if name == "type":
        return _s_enum("foxglove.LineType", {"LINE_STRIP": 0, "LINE_LOOP": 1, "LINE_LIST": 2})
    if name == "data":
        return {"type": "string", "contentEncoding": "base64"}
    if name in ("scale_invariant", "billboard", "override_color"):
        return {"type": "boolean"}
    if name in ("text", "url", "media_type"):
        return {"type": "string"}
    return {"type": "number"}


def _primitives() -> dict:
    return {
        key: _s_array(
            _s_object(f"foxglove.{kind}Primitive", {f: _primitive_field(f) for f in fields.split()})
        )
        for key, (kind, fields) in _PRIMITIVES.items()
    }


#: JSON Schema of ``foxglove.FrameTransform`` (``/tf``).
FRAME_TRANSFORM_SCHEMA: dict = _s_object(
    "foxglove.FrameTransform",
    {
        "timestamp": _s_time(),
        "parent_frame_id": _STRING,
        "child_frame_id": _STRING,
        "translation": _s_vector3(),
        "rotation": _s_numbers("foxglove.Quaternion", "xyzw"),
    },
    "A transform between two reference frames in 3D space",
)

_SCENE_ENTITY = _s_object(
    "foxglove.SceneEntity",
    {
        "timestamp": _s_time(),
        "frame_id": _STRING,
        "id": {"type": "string", "description": "Replaces any earlier entity with this id"},
        "lifetime": _s_time("duration"),
        "frame_locked": {"type": "boolean", "description": "Follow frame_id as it moves"},
        "metadata": _s_array(
            _s_object("foxglove.KeyValuePair", {"key": _STRING, "value": _STRING})
        ),
        **_primitives(),
    },
    "A visual element in a 3D scene",
)

_SCENE_DELETION = _s_object(
    "foxglove.SceneEntityDeletion",
    {
        "timestamp": _s_time(),
        "type": _s_enum("foxglove.SceneEntityDeletionType", {"MATCHING_ID": 0, "ALL": 1}),
        "id": _STRING,
    },
    "Command to remove previously published entities",
)

#: JSON Schema of ``foxglove.SceneUpdate`` (``/robot/scene``).
SCENE_UPDATE_SCHEMA: dict = _s_object(
    "foxglove.SceneUpdate",
    {"deletions": _s_array(_SCENE_DELETION), "entities": _s_array(_SCENE_ENTITY)},
    "An update to the entities displayed in a 3D scene",
)

#: JSON Schema of ``foxglove.Log`` (``/log``).
LOG_SCHEMA: dict = _s_object(
    "foxglove.Log",
    {
        "timestamp": _s_time(),
        "level": _s_enum(
            "foxglove.LogLevel",
            {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5},
        ),
        "message": _STRING,
        "name": {"type": "string", "description": "Process or node name"},
        "file": _STRING,
        "line": {"type": "integer", "minimum": 0},
    },
    "A log message",
)
