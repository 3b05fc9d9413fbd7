"""run.mcap writer: :class:`RunLogger`, the streaming MCAP writer every run logs through.

Every channel is JSON (message encoding ``json``) with a JSON Schema (schema encoding
``jsonschema``), the Foxglove ones too (``foxglove.FrameTransform``, ``foxglove.SceneUpdate``,
``foxglove.Log`` under their official names); the channels and schemas are those of
:data:`gpcbench.log.topics.TOPICS`. Files are zstd-chunked with chunk, data-section and
summary CRCs, and carry one metadata record ``gpcbench.run`` plus the attachments the caller
gives (normally ``config.yaml``).

Time is simulated time from step 0: ``log_time = publish_time = step * dt_ns`` with
``dt_ns = round(sample_time * 1e9)``, an integer product and never an accumulated float;
``sequence = step``. Non-finite floats (NaN, ±inf) are written as JSON ``null``
(:mod:`gpcbench.log.encoding`); :func:`gpcbench.log.read_run` maps ``null`` back to NaN.

Examples
--------
>>> import tempfile, pathlib
>>> from gpcbench.log import topics, read_run
>>> path = pathlib.Path(tempfile.mkdtemp()) / "run.mcap"
>>> with RunLogger(path, sample_time=0.02, metadata={"seed": "0"}) as log:
...     log.log("/tracking/error", 0, topics.tracking_error(0.0, [0.0] * 3, [0.0, 0.1, 0.0]))
>>> read_run(path).topics["/tracking/error"]["position"]
array([0.1])
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from gpcbench.log.encoding import encode_message
from gpcbench.log.topics import TOPICS, event

__all__ = ["RUN_METADATA_NAME", "RunLogger"]

#: Name of the metadata record holding the run's key/value metadata.
RUN_METADATA_NAME = "gpcbench.run"


class RunLogger:
    """Writes run.mcap; a context manager that always finishes the file.

    Parameters
    ----------
    path : str or Path
        File to create (overwritten if it exists).
    sample_time : float > 0
        Sample time [s]; message times are ``step * round(sample_time * 1e9)`` ns.
    metadata : dict of str to str
        Written as the metadata record ``gpcbench.run`` on close (with ``sample_time_ns``
        added unless given).
    attachments : dict of str to (str, bytes), optional
        name -> (media type, data), written on close, e.g.
        ``{"config.yaml": ("application/yaml", data)}``.
    chunk_size : int, optional
        Uncompressed bytes per chunk; smaller chunks lose less on a crash.
    library : str, optional
        Header ``library`` field.
    sink : callable, optional
        ``sink(topic, log_time_ns, data)`` receives every message as it is written (its
        encoded bytes), e.g. :meth:`gpcbench.log.live.LiveServer.publish` for a live view.
    topics : iterable of str, optional
        The channels of this file (default every topic of :data:`~gpcbench.log.topics.TOPICS`).
        A file whose writer logs only some topics (plan.mcap) names them, so that no channel of
        the file is without messages.

    Notes
    -----
    The channels are registered up front (every topic of :data:`~gpcbench.log.topics.TOPICS`
    unless `topics` says otherwise), so a run's file has the same channel set whatever happened.
    :meth:`close` (also run by ``__exit__``, whether or not an exception is propagating) writes metadata and
    attachments, then the summary and footer, so even a failed run leaves a file that indexed
    readers open.
    """

    def __init__(self, path: str | Path, *, sample_time: float, metadata: Mapping[str, str],
                 attachments: Mapping[str, tuple[str, bytes]] | None = None,
                 chunk_size: int = 256 * 1024, library: str = "gpcbench",
                 sink: Callable[[str, int, bytes], None] | None = None,
                 topics: Iterable[str] | None = None) -> None:
        dt = float(sample_time)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"sample_time must be a finite number > 0 [s], got {sample_time!r}")
        self._sample_time = dt
        self._sink = sink
        self._dt_ns = round(dt * 1e9)
        if self._dt_ns < 1:
            raise ValueError(f"sample_time ({sample_time} s) is below 1 ns")
        self._metadata = _check_metadata(metadata)
        self._attachments = _check_attachments(attachments or {})
        self.path = Path(path)
        names = list(TOPICS) if topics is None else list(topics)
        unknown = sorted(set(names) - set(TOPICS))
        if unknown:
            raise ValueError(f"unknown topics {', '.join(unknown)}; expected some of {', '.join(TOPICS)}")
        self.message_counts: dict[str, int] = dict.fromkeys(names, 0)
        self._closed = False
        self._file = open(self.path, "wb")  # closed by close()
        try:
            self._writer = Writer(self._file, chunk_size=chunk_size, enable_crcs=True,
                                  compression=CompressionType.ZSTD, enable_data_crcs=True)
            self._writer.start(profile="", library=library)
            self._channel_ids: dict[str, int] = {}
            for topic in (TOPICS[name] for name in self.message_counts):
                schema_id = self._writer.register_schema(
                    name=topic.schema_name, encoding=SchemaEncoding.JSONSchema,
                    data=topic.schema_data)
                self._channel_ids[topic.name] = self._writer.register_channel(
                    topic=topic.name, message_encoding=MessageEncoding.JSON, schema_id=schema_id)
        except BaseException:
            self._closed = True
            self._file.close()
            raise

    @property
    def sample_time(self) -> float:
        """Sample time [s], as given."""
        return self._sample_time

    @property
    def sample_time_ns(self) -> int:
        """Sample time [ns] used for every log time."""
        return self._dt_ns

    def log(self, topic: str, step: int, message: dict | bytes) -> None:
        """Write one message at ``step * sample_time``.

        Parameters
        ----------
        topic : str
            One of :data:`~gpcbench.log.topics.TOPICS`.
        step : int >= 0
            Sample index; also the message sequence number.
        message : dict or bytes
            JSON-ready dict (numpy scalars and arrays allowed; non-finite floats become null),
            or a message already encoded the same way (the per-step Foxglove messages,
            :func:`gpcbench.log.scene.dynamic_scene_json`), written as it is.
        """
        channel_id = self._channel_ids.get(topic)
        if channel_id is None:
            raise ValueError(f"topic {topic!r} is not a channel of this file; expected one of "
                             f"{', '.join(self._channel_ids)}")
        if self._closed:
            raise RuntimeError(f"RunLogger for {self.path} is closed")
        step = operator.index(step)
        if step < 0:
            raise ValueError(f"step must be >= 0, got {step}")
        if isinstance(message, bytes):
            data = message
        else:
            try:
                data = encode_message(message)
            except TypeError as exc:
                raise TypeError(f"{topic} step {step}: {exc}") from None
        # log_time = publish_time from the integer step, never an accumulated float.
        t_ns = step * self._dt_ns
        self._writer.add_message(channel_id, log_time=t_ns, data=data, publish_time=t_ns,
                                 sequence=step)
        self.message_counts[topic] += 1
        if self._sink is not None:
            self._sink(topic, t_ns, data)

    def log_event(self, step: int, level: int | str, message: str, name: str = "gpcbench", *,
                  file: str = "", line: int = 0) -> None:
        """Write a ``foxglove.Log`` event on ``/log``.

        Parameters
        ----------
        step : int >= 0
            Sample index of the event.
        level : int or str
            1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL (0 UNKNOWN), or one of those names.
        message : str
            Text.
        name : str, optional
            Source name.
        file, line : optional
            Source location, if the caller wants one.
        """
        t_ns = operator.index(step) * self._dt_ns
        self.log(event.name, step, event(t_ns, level, message, name, file, line))

    def close(self) -> None:
        """Write metadata and attachments, then the summary and footer; idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            try:
                self._writer.add_metadata(RUN_METADATA_NAME,
                                          {"sample_time_ns": str(self._dt_ns), **self._metadata})
                for name, (media_type, data) in self._attachments.items():
                    self._writer.add_attachment(create_time=0, log_time=0, name=name,
                                                media_type=media_type, data=data)
            finally:
                self._writer.finish()
        finally:
            self._file.close()

    def __enter__(self) -> RunLogger:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close()


def _check_metadata(metadata: Mapping[str, str]) -> dict[str, str]:
    bad = [k for k, v in metadata.items() if not (isinstance(k, str) and isinstance(v, str))]
    if bad:
        raise TypeError(f"metadata must map str to str; not str: {', '.join(map(repr, bad))}")
    return dict(metadata)


def _check_attachments(attachments: Mapping) -> dict[str, tuple[str, bytes]]:
    for name, value in attachments.items():
        ok = (isinstance(name, str) and isinstance(value, tuple) and len(value) == 2
              and isinstance(value[0], str) and isinstance(value[1], bytes | bytearray))
        if not ok:
            raise TypeError(f"attachment {name!r} must be (media_type: str, data: bytes)")
    return {name: (media, bytes(data)) for name, (media, data) in attachments.items()}
