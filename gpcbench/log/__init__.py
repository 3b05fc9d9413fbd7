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

from gpcbench.log.encoding import encode_message
from gpcbench.log.reader import RunData, describe_error, read_run
from gpcbench.log.recorder import McapRecorder
from gpcbench.log.topics import DEFAULT_SKIPPED_TOPICS, STATS_STAGES, TOPICS, Topic
from gpcbench.log.writer import RUN_METADATA_NAME, RunLogger

__all__ = ["DEFAULT_SKIPPED_TOPICS", "RUN_METADATA_NAME", "STATS_STAGES", "TOPICS", "McapRecorder",
           "RunData", "RunLogger", "Topic", "describe_error", "encode_message", "read_run"]
