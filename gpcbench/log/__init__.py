"""Run logging: the run.mcap message layout, its writer and reader, the Foxglove scene, run directories.

Modules, by job:

``topics``
    The message layout: one :class:`Topic` per channel (name, JSON Schema, message builder).
``writer``
    :class:`RunLogger`, the streaming MCAP writer.
``reader``
    :func:`read_run` (a run directory or an MCAP file into numpy columns) and :class:`RunData`.
``recorder``
    :class:`McapRecorder`, the closed loop's per-sample callback.
``scene``, ``foxglove_schemas``
    The robot as Foxglove 3D-panel messages, and the Foxglove JSON Schemas.
``encoding``
    Strict compact JSON (non-finite floats as ``null``).
``rundir``
    Run directories: names, atomic creation, meta.json.

Examples
--------
>>> from gpcbench.log import TOPICS
>>> list(TOPICS)[:3]
['/reference', '/state', '/measurement']
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gpcbench.log.encoding import encode_message
    from gpcbench.log.reader import RunData, describe_error, read_run
    from gpcbench.log.recorder import McapRecorder
    from gpcbench.log.topics import DEFAULT_SKIPPED_TOPICS, STATS_STAGES, TOPICS, Topic
    from gpcbench.log.writer import RUN_METADATA_NAME, RunLogger

#: Public name -> the module defining it. Imported on first use, so that importing one light
#: submodule (``gpcbench.log.rundir``) does not load the MCAP library and the numerics.
_EXPORTS = {
    "encode_message": "encoding",
    "RunData": "reader", "describe_error": "reader", "read_run": "reader",
    "McapRecorder": "recorder",
    "DEFAULT_SKIPPED_TOPICS": "topics", "STATS_STAGES": "topics", "TOPICS": "topics",
    "Topic": "topics",
    "RUN_METADATA_NAME": "writer", "RunLogger": "writer",
}

__all__ = ["DEFAULT_SKIPPED_TOPICS", "RUN_METADATA_NAME", "STATS_STAGES", "TOPICS", "McapRecorder",
           "RunData", "RunLogger", "Topic", "describe_error", "encode_message", "read_run"]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
