"""The run.mcap message layout: one definition per topic.

Each topic is a :class:`Topic`: its name, schema name and JSON Schema, and the function that
builds its message from the loop's data. The writer (:class:`gpcbench.log.RunLogger`)
registers one channel per entry of :data:`TOPICS`; the closed-loop recorder
(:class:`gpcbench.log.recorder.McapRecorder`) and the plan writer (:mod:`gpcbench.plan.run`)
build every message by calling the topic; the reader and the report take topic names and
field names from here.

The gpcbench topics are JSON objects whose fields are listed once, in the decorator of their
builder; the builder returns the values in that order and the message is
``dict(zip(fields, values, strict=True))``, so the schema, the message and its key order
cannot disagree. Numbers may be null: a non-finite value, or "does not apply" (PSD has no
cost; a stage that did not run has no time). The Foxglove topics (``/tf``, ``/robot/scene``,
``/log``) use Foxglove's schemas (:mod:`gpcbench.log.foxglove_schemas`) and the builders of
:mod:`gpcbench.log.scene`.

Examples
--------
>>> tracking_error(0.5, [0.1, 0.0, 0.02], [0.1, -0.003, 0.0])
{'t': 0.5, 'ex': 0.0, 'ez': 0.003, 'epsi': 0.02, 'position': 0.003, 'rotation': 0.02}
>>> tracking_error.name, tracking_error.schema_name
('/tracking/error', 'gpcbench.TrackingError')
>>> STATS_STAGES[:2]
('kinematics', 'observer')
"""

from __future__ import annotations

import dataclasses
import json
import math
import operator
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpcbench.control.gpc import STAGES
from gpcbench.log import scene
from gpcbench.log.foxglove_schemas import FRAME_TRANSFORM_SCHEMA, LOG_SCHEMA, SCENE_UPDATE_SCHEMA

__all__ = ["ACCELERATION", "DEFAULT_SKIPPED_TOPICS", "ERROR", "LOG_LEVELS", "POSE", "STATS_STAGES",
           "TOPICS", "Topic", "VELOCITY", "controller_stats", "drive_force", "estimate", "event",
           "measurement", "reference", "robot_scene", "state", "tracking_error", "transform"]

#: Pose fields: platform position x, z [m] and rotation psi [rad].
POSE = ("x", "z", "psi")
#: Velocity fields [m/s, m/s, rad/s].
VELOCITY = ("vx", "vz", "omega")
#: Acceleration fields [m/s², m/s², rad/s²].
ACCELERATION = ("ax", "az", "alpha")
#: Tracking-error fields, reference minus true pose [m, m, rad].
ERROR = ("ex", "ez", "epsi")
#: The ``stages`` of ``/controller/stats``: the controller's whole step, encoders → forward
#: kinematics → observer → GPC (:data:`gpcbench.control.gpc.STAGES`).
STATS_STAGES = STAGES

_SOLVE_STAGES = STATS_STAGES[2:]
if STATS_STAGES[:2] != ("kinematics", "observer"):  # controller_stats relies on this order
    raise AssertionError(f"unexpected stage order {STATS_STAGES}")

#: Topics :func:`gpcbench.log.read_run` skips unless asked for (large, and only for the 3D panel).
DEFAULT_SKIPPED_TOPICS = ("/tf", "/robot/scene")

#: ``foxglove.Log`` levels by name (:meth:`RunLogger.log_event` also takes the integers 0..5).
LOG_LEVELS = {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "WARN": 3, "ERROR": 4,
              "FATAL": 5, "CRITICAL": 5}


@dataclass(frozen=True)
class Topic:
    """One channel of run.mcap: its name, schema and message builder.

    Attributes
    ----------
    name : str
        Topic, e.g. ``/state``.
    schema_name : str
        Schema name, ``gpcbench.*`` or ``foxglove.*``.
    schema : dict
        JSON Schema of the message.
    build : callable
        Builds one message (a JSON-ready dict, or already-encoded JSON bytes) from the loop's
        data; calling the topic calls it.
    numbers : callable or None
        For a message of fixed shape: takes the same arguments as `build` and returns the
        message's numbers, flat (``build(*a)`` is ``shape(*numbers(*a))``, encoded). The
        per-sample recorder encodes these through :class:`~gpcbench.log.encoding.MessageTemplates`.
    shape : callable or None
        The message (a dict) from its flat numbers.
    count : int
        How many numbers `numbers` returns.
    """

    name: str
    schema_name: str
    schema: dict
    build: Callable[..., Any] = dataclasses.field(repr=False)
    numbers: Callable[..., tuple] | None = dataclasses.field(default=None, repr=False)
    shape: Callable[..., dict] | None = dataclasses.field(default=None, repr=False)
    count: int = 0

    @property
    def fields(self) -> tuple[str, ...]:
        """Top-level field names of the message, in order."""
        return tuple(self.schema.get("properties", {}))

    def field(self, name: str) -> str:
        """Return ``name`` after checking that it is a field of the message.

        Parameters
        ----------
        name : str
            Field name (``"stages.solve"`` for a nested one).

        Returns
        -------
        str
            ``name``.

        Raises
        ------
        KeyError
            The message has no such field.
        """
        properties = self.schema.get("properties", {})
        head, _, rest = name.partition(".")
        if head not in properties or (rest and rest not in properties[head].get("properties", {})):
            raise KeyError(f"{self.name} has no field {name!r}; it has {', '.join(self.fields)}")
        return name

    @property
    def schema_data(self) -> bytes:
        """The JSON Schema as compact UTF-8 bytes (the MCAP Schema record's data)."""
        return json.dumps(self.schema, separators=(",", ":")).encode()

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        """Build one message (see :attr:`build`)."""
        return self.build(*args, **kwargs)


# --- The gpcbench topics -------------------------------------------------------------------

#: Descriptions of the gpcbench fields (with units).
_FIELDS = {
    "t": "simulated time [s]",
    "x": "platform position x [m]",
    "z": "platform position z, up [m]",
    "psi": "platform rotation, counterclockwise from +x toward +z [rad]",
    "vx": "velocity x [m/s]",
    "vz": "velocity z [m/s]",
    "omega": "angular velocity [rad/s]",
    "ax": "acceleration x [m/s^2]",
    "az": "acceleration z [m/s^2]",
    "alpha": "angular acceleration [rad/s^2]",
    "q": "drive (carriage) positions [m]",
    "dq": "drive velocities [m/s]",
    "fk_residual": "forward-kinematics least-squares residual [m]",
    "consistency_residual": "drive consistency residual (q2-q1)/2a - (q4-q3)/2b [-]",
    "applied": "applied drive forces, after saturation [N]",
    "commanded": "commanded drive forces, before saturation [N]",
    "saturated": "drive force saturated",
    "internal_force": "internal (null-space, preload) force [N]",
    "ex": "position error x, reference minus true [m]",
    "ez": "position error z, reference minus true [m]",
    "epsi": "rotation error, reference minus true [rad]",
    "position": "Euclidean position error |(ex, ez)| [m]",
    "rotation": "rotation error |epsi| [rad]",
    "cost": "criterion value at the optimum (null for PSD) [-]",
    "step_time_us": "whole controller step [us]",
    "deadline_miss": "the step took longer than the sample time",
    "stages": "time per stage of the controller step [us]",
    "active_set": "constrained GPC: constraints active at the solution (null without constraints) [-]",
    "qp_iterations": "constrained GPC: active-set changes of the solve (null without constraints) [-]",
}
_PER_DRIVE = {"q", "dq", "applied", "commanded", "saturated"}  # one value per drive
_BOOLEAN = {"saturated", "deadline_miss"}
_NUMBER = {"type": ["number", "null"]}
_INTEGER = {"type": ["integer", "null"]}
_COUNTS = {"active_set", "qp_iterations"}


def _field_schema(name: str) -> dict:
    if name == "stages":
        stages = {stage: {**_NUMBER, "description": f"{stage} [us]"} for stage in STATS_STAGES}
        return {"type": "object", "description": _FIELDS[name], "properties": stages,
                "required": list(STATS_STAGES)}
    value = {"type": "boolean"} if name in _BOOLEAN else _INTEGER if name in _COUNTS else _NUMBER
    if name in _PER_DRIVE:
        return {"type": "array", "items": value, "minItems": 4, "maxItems": 4,
                "description": _FIELDS[name]}
    return {**value, "description": _FIELDS[name]}


def _width(key: str) -> int:
    """How many flat numbers field `key` takes (4 per drive, one per stage, else 1)."""
    return 4 if key in _PER_DRIVE else len(STATS_STAGES) if key == "stages" else 1


def _shape_of(keys: Sequence[str]) -> Callable[..., dict]:
    """Return the builder of the message with fields `keys` from its flat numbers."""
    spans = []
    start = 0
    for key in keys:
        spans.append((key, start, _width(key)))
        start += _width(key)

    def shape(*numbers: Any) -> dict:
        if len(numbers) != start:
            raise ValueError(f"expected {start} numbers, got {len(numbers)}")
        out: dict[str, Any] = {}
        for key, i, width in spans:
            if key == "stages":
                out[key] = dict(zip(STATS_STAGES, numbers[i:i + width], strict=True))
            elif key in _PER_DRIVE:
                out[key] = list(numbers[i:i + width])
            else:
                out[key] = numbers[i]
        return out

    return shape


def _gpcbench_topic(name: str, schema_name: str, description: str,
                    fields: Sequence[str]) -> Callable[[Callable[..., tuple]], Topic]:
    """Turn a function returning a message's numbers (``t`` first, flat) into its :class:`Topic`.

    The function returns the numbers of the fields in order, a per-drive field as its 4
    values in line and ``stages`` as one value per :data:`STATS_STAGES`; the schema, the dict
    form and the encoded template all come from `fields`, so they cannot disagree.
    """
    keys = ("t", *fields)
    properties = {key: _field_schema(key) for key in keys}
    schema = {"title": schema_name, "description": description, "type": "object",
              "properties": properties, "required": list(properties)}
    shape = _shape_of(keys)

    def wrap(numbers: Callable[..., tuple]) -> Topic:
        def build(*args: Any) -> dict:
            return shape(*numbers(*args))

        build.__name__ = numbers.__name__
        build.__doc__ = numbers.__doc__
        return Topic(name, schema_name, schema, build, numbers, shape, sum(map(_width, keys)))

    return wrap


def _list(values: Any) -> list:
    # Plain Python numbers: cheaper to encode than numpy scalars, and the same JSON. A list is
    # used as it is (the recorder converts each array once).
    if type(values) is list:
        return values
    return values.tolist() if isinstance(values, np.ndarray) else list(values)


@_gpcbench_topic("/reference", "gpcbench.Reference", "Reference trajectory sample",
                 (*POSE, *VELOCITY, *ACCELERATION))
def reference(t: float, pose: Sequence[float], velocity: Sequence[float],
              acceleration: Sequence[float]) -> tuple:
    """Build ``/reference``: t [s], pose (3,), velocity (3,), acceleration (3,) (SI)."""
    return (t, *_list(pose), *_list(velocity), *_list(acceleration))


@_gpcbench_topic("/state", "gpcbench.State", "True plant state",
                 (*POSE, *VELOCITY, "q", "dq"))
def state(t: float, pose: Sequence[float], velocity: Sequence[float], q: Sequence[float],
          dq: Sequence[float]) -> tuple:
    """Build ``/state``: t [s], pose (3,), velocity (3,), drive positions q (4,) [m], dq (4,) [m/s]."""
    return (t, *_list(pose), *_list(velocity), *_list(q), *_list(dq))


@_gpcbench_topic("/measurement", "gpcbench.Measurement",
                 "Encoder drive positions and their forward kinematics",
                 ("q", *POSE, "fk_residual", "consistency_residual"))
def measurement(t: float, q: Sequence[float], pose: Sequence[float], fk_residual: float,
                consistency_residual: float) -> tuple:
    """Build ``/measurement``: t [s], encoder q (4,) [m], its forward kinematics (3,), residuals."""
    return (t, *_list(q), *_list(pose), fk_residual, consistency_residual)


@_gpcbench_topic("/estimate", "gpcbench.Estimate", "Observer estimate",
                 (*POSE, *VELOCITY, *ACCELERATION))
def estimate(t: float, x_hat: Sequence[float]) -> tuple:
    """Build ``/estimate``: t [s] and the first 9 entries of x̂ (pose, velocity, acceleration)."""
    return (t, *_list(x_hat[:9]))


@_gpcbench_topic("/control/drive_force", "gpcbench.DriveForce", "Drive forces",
                 ("applied", "commanded", "saturated", "internal_force"))
def drive_force(t: float, applied: Sequence[float], commanded: Sequence[float],
                saturated: Sequence[bool], internal_force: float) -> tuple:
    """Build ``/control/drive_force``: t [s], forces (4,) [N] after and before saturation, flags (4,)."""
    return (t, *_list(applied), *_list(commanded), *_list(saturated), internal_force)


@_gpcbench_topic("/tracking/error", "gpcbench.TrackingError", "Reference minus true platform pose",
                 (*ERROR, "position", "rotation"))
def tracking_error(t: float, reference_pose: Sequence[float], pose: Sequence[float]) -> tuple:
    """Build ``/tracking/error`` from the reference and true poses (3,) [m, m, rad]."""
    (rx, rz, rpsi), (x, z, psi) = _list(reference_pose), _list(pose)
    ex, ez, epsi = rx - x, rz - z, rpsi - psi
    return (t, ex, ez, epsi, math.hypot(ex, ez), abs(epsi))


@_gpcbench_topic("/controller/stats", "gpcbench.ControllerStats", "Controller cost and timing",
                 ("cost", "step_time_us", "deadline_miss", "stages", "active_set", "qp_iterations"))
def controller_stats(t: float, cost: float | None, step_time: float, sample_time: float,
                     stage_times: Mapping[str, float], observer_time: float | None,
                     active_set: int | None = None, qp_iterations: int | None = None,
                     kinematics_time: float | None = None) -> tuple:
    """Build ``/controller/stats``; times in [s] (written in [µs]), a stage not timed is null.

    ``stage_times`` maps names of :data:`gpcbench.control.gpc.SOLVE_STAGES` to seconds (the
    forward kinematics and the observer come as `kinematics_time` and `observer_time`); the step is a
    deadline miss when ``step_time > sample_time``. ``active_set`` and ``qp_iterations`` (the
    constrained GPC's active-set size and iterations) are null without constraints.
    """
    # STATS_STAGES is (kinematics, observer, *SOLVE_STAGES); no dict per sample.
    times = (kinematics_time, observer_time, *map(stage_times.get, _SOLVE_STAGES))
    stages = [None if value is None else value * 1e6 for value in times]
    return (t, cost, step_time * 1e6, step_time > sample_time, *stages, active_set, qp_iterations)


# --- The Foxglove topics -------------------------------------------------------------------

def _log_message(t_ns: int, level: int | str, message: str, name: str = "gpcbench",
                 file: str = "", line: int = 0) -> dict:
    """Build ``foxglove.Log``: level 0..5 or one of :data:`LOG_LEVELS`, text, source."""
    if isinstance(level, str):
        value = LOG_LEVELS.get(level.upper())
    else:
        value = operator.index(level) if 0 <= operator.index(level) <= 5 else None
    if value is None:
        raise ValueError(f"log level must be 0..5 or one of {', '.join(LOG_LEVELS)}, got {level!r}")
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"timestamp": {"sec": sec, "nsec": nsec}, "level": value, "message": str(message),
            "name": str(name), "file": str(file), "line": int(line)}


#: ``/log``: run start and end, saturation and other events (:meth:`RunLogger.log_event`).
event = Topic("/log", "foxglove.Log", LOG_SCHEMA, _log_message)
#: ``/tf``: world → platform every step, already encoded (:func:`scene.frame_transform_json`).
transform = Topic("/tf", "foxglove.FrameTransform", FRAME_TRANSFORM_SCHEMA,
                  scene.frame_transform_json, scene.frame_transform_numbers,
                  scene.frame_transform_shape, scene.FRAME_TRANSFORM_NUMBERS)
#: ``/robot/scene``: the moving parts every step, already encoded
#: (:func:`scene.dynamic_scene_json`); the fixed parts once at step 0 (:func:`scene.static_scene`).
robot_scene = Topic("/robot/scene", "foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA,
                    scene.dynamic_scene_json, scene.dynamic_scene_numbers,
                    scene.dynamic_scene_shape, scene.DYNAMIC_SCENE_NUMBERS)

#: Every channel of run.mcap by topic, in registration order.
TOPICS: dict[str, Topic] = {topic.name: topic for topic in (
    reference, state, measurement, estimate, drive_force, tracking_error, controller_stats,
    event, transform, robot_scene)}
