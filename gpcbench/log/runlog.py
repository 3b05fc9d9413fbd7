"""The former home of the run.mcap writer and reader, kept for old import paths.

The layout, writer and reader now live in :mod:`gpcbench.log.topics`,
:mod:`gpcbench.log.writer` and :mod:`gpcbench.log.reader`; import them from
:mod:`gpcbench.log` (``from gpcbench.log import RunLogger, read_run``). This module only
re-exports those names.
"""

from __future__ import annotations

from gpcbench.log.encoding import encode_message
from gpcbench.log.reader import RunData, describe_error, read_run
from gpcbench.log.topics import DEFAULT_SKIPPED_TOPICS, LOG_LEVELS, TOPICS
from gpcbench.log.writer import RUN_METADATA_NAME, RunLogger

__all__ = ["DEFAULT_SKIPPED_TOPICS", "LOG_LEVELS", "RUN_METADATA_NAME", "TOPICS", "RunData",
           "RunLogger", "describe_error", "encode_message", "read_run"]
