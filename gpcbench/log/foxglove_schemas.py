"""JSON Schemas of the Foxglove messages gpcbench writes (``/tf``, ``/robot/scene``, ``/log``).

Transcribed from Foxglove's published JSON schemas (foxglove/foxglove-sdk,
``schemas/jsonschema/*.json``): the same titles, fields, types, enums and required lists, with
shorter descriptions. The recent optional provenance fields (``message_id``, ``lineage``) are
left out: no gpcbench message sets them. :mod:`gpcbench.log.topics` registers them under their
official names (``foxglove.FrameTransform``, ``foxglove.SceneUpdate``, ``foxglove.Log``).

Examples
--------
>>> FRAME_TRANSFORM_SCHEMA["title"], sorted(LOG_SCHEMA["properties"])[:2]
('foxglove.FrameTransform', ['file', 'level'])
"""

from __future__ import annotations

__all__ = ["FRAME_TRANSFORM_SCHEMA", "LOG_SCHEMA", "SCENE_UPDATE_SCHEMA"]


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
