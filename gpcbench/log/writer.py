"""run.mcap writer: :class:`RunLogger`, the streaming MCAP writer every run logs through.

Every channel is JSON (message encoding ``json``) with a JSON Schema (schema encoding
``jsonschema``), the Foxglove ones too (``foxglove.FrameTransform``, ``foxglove.SceneUpdate``,
``foxglove.Log`` under their official names); the channels and schemas are those of
:data:`gpcbench.log.topics.TOPICS`. The file is written by the Foxglove SDK's MCAP writer
(``foxglove.open_mcap``, a Rust core: about 0.6 µs per message against 3.6 µs for the pure
Python ``mcap`` writer, which alone would cost more than the 25 µs a sample may spend on its
log), zstd-chunked with chunk, data-section, attachment and summary CRCs, and carries one
metadata record ``gpcbench.run`` plus the attachments the caller gives (normally
``config.yaml``). Chunks are written as they fill, so a run that is stopped keeps what it
logged; :meth:`RunLogger.close` (also on an exception) finishes the file.

Time: ``log_time = publish_time = start_ns + step * dt_ns`` with
``dt_ns = round(sample_time * 1e9)``, an integer product and never an accumulated float.
``start_ns`` is the run's wall-clock start (``gpcbench run``; kept in meta.json), or 0 for
simulated time from step 0 (``--log-time sim``, diffable files). The SDK numbers each
channel's messages 1, 2, ... (``sequence``). A channel is in the file once it has a message,
so no file declares a channel it has no message on. Non-finite floats (NaN, ±inf) are written
as JSON ``null`` (:mod:`gpcbench.log.encoding`); :func:`gpcbench.log.read_run` maps ``null``
back to NaN.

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

import logging
import math
import operator
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import foxglove
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from gpcbench.log.encoding import encode_message
from gpcbench.log.topics import TOPICS, event

__all__ = ["RUN_METADATA_NAME", "TOPICS_KEY", "RunLogger"]

#: zstd level of the chunks: level 1 costs about 60 % of the default level's time per sample
#: for a file 7 % larger (4.4x smaller than uncompressed on a default run).
COMPRESSION_LEVEL = 1
#: Where the SDK reports a message it could not write.
_SINK_ERRORS = logging.getLogger("foxglove.log_sink_set")
#: Name of the metadata record holding the run's key/value metadata.
RUN_METADATA_NAME = "gpcbench.run"
#: Key of that record listing the file's topics (comma-separated): a topic the file may hold
#: but has no message on (no channel) reads back as empty columns.
TOPICS_KEY = "topics"


class RunLogger:
    """Writes run.mcap; a context manager that always finishes the file.

    Parameters
    ----------
    path : str or Path
        File to create (overwritten if it exists).
    sample_time : float > 0
        Sample time [s]; message times are ``start_ns + step * round(sample_time * 1e9)`` ns.
    metadata : dict of str to str
        Written as the metadata record ``gpcbench.run`` on close (with ``sample_time_ns``,
        ``log_time_start_ns`` and ``topics`` added unless given).
    attachments : dict of str to (str, bytes), optional
        name -> (media type, data), written on close, e.g.
        ``{"config.yaml": ("application/yaml", data)}``.
    chunk_size : int, optional
        Uncompressed bytes per chunk; smaller chunks lose less on a crash.
    sink : callable, optional
        ``sink(topic, log_time_ns, data)`` receives every message as it is written (its
        encoded bytes), e.g. :meth:`gpcbench.log.live.LiveServer.publish` for a live view.
    topics : iterable of str, optional
        The topics this file may hold (default every topic of
        :data:`~gpcbench.log.topics.TOPICS`); logging another is an error.
    start_ns : int >= 0, optional
        Log time of step 0 [ns since the Unix epoch]; 0 (the default) logs simulated time.

    Notes
    -----
    :meth:`close` (also run by ``__exit__``, whether or not an exception is propagating) writes
    metadata and attachments, then the summary and footer, so even a failed run leaves a file
    that indexed readers open.
    """

    def __init__(self, path: str | Path, *, sample_time: float, metadata: Mapping[str, str],
                 attachments: Mapping[str, tuple[str, bytes]] | None = None,
                 chunk_size: int = 256 * 1024,
                 sink: Callable[[str, int, bytes], None] | None = None,
                 topics: Iterable[str] | None = None, start_ns: int = 0) -> None:
        dt = float(sample_time)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"sample_time must be a finite number > 0 [s], got {sample_time!r}")
        self._sample_time = dt
        self._sink = sink
        self._dt_ns = round(dt * 1e9)
        if self._dt_ns < 1:
            raise ValueError(f"sample_time ({sample_time} s) is below 1 ns")
        self._start_ns = operator.index(start_ns)
        if self._start_ns < 0:
            raise ValueError(f"start_ns must be >= 0, got {start_ns}")
        self._metadata = _check_metadata(metadata)
        self._attachments = _check_attachments(attachments or {})
        self.path = Path(path)
        names = list(TOPICS) if topics is None else list(topics)
        unknown = sorted(set(names) - set(TOPICS))
        if unknown:
            raise ValueError(f"unknown topics {', '.join(unknown)}; expected some of {', '.join(TOPICS)}")
        self.message_counts: dict[str, int] = dict.fromkeys(names, 0)
        self._closed = True
        self._context = foxglove.Context()
        options = MCAPWriteOptions(compression=MCAPCompression.Zstd, chunk_size=int(chunk_size),
                                   compression_level=COMPRESSION_LEVEL, compression_threads=0)
        try:
            self._writer = foxglove.open_mcap(self.path, allow_overwrite=True, context=self._context,
                                              writer_options=options)
        except OSError:
            raise
        except Exception as exc:  # the SDK reports an I/O failure as a plain RuntimeError
            raise OSError(f"{self.path}: cannot write ({exc})") from None
        self._closed = False
        self._write_error: str | None = None
        _SINK_ERRORS.addFilter(self._sink_error)
        # The SDK's raw channel (``Channel.base``): the message is already encoded.
        self._channels = {
            topic.name: foxglove.Channel(
                topic.name, message_encoding="json", context=self._context,
                schema=foxglove.Schema(name=topic.schema_name, encoding="jsonschema",
                                       data=topic.schema_data)).base
            for topic in (TOPICS[name] for name in self.message_counts)}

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
        channel = self._channels.get(topic)
        if channel is None:
            raise ValueError(f"topic {topic!r} is not a channel of this file; expected one of "
                             f"{', '.join(self._channels)}")
        if isinstance(message, bytes):
            data = message
        else:
            try:
                data = encode_message(message)
            except TypeError as exc:
                raise TypeError(f"{topic} step {step}: {exc}") from None
        self._write(((topic, channel),), step, (data,))

    def channels(self, topics: Sequence[str]) -> tuple[tuple[str, Any], ...]:
        """Return the channels of `topics`, for :meth:`log_encoded` (the per-sample fast path).

        Parameters
        ----------
        topics : sequence of str
            Topics of this file.

        Returns
        -------
        tuple
            One opaque handle per topic, in order.
        """
        missing = [name for name in topics if name not in self._channels]
        if missing:
            raise ValueError(f"topics {', '.join(missing)} are not channels of this file")
        return tuple((name, self._channels[name]) for name in topics)

    def log_encoded(self, channels: tuple[tuple[str, Any], ...], step: int,
                    data: Sequence[bytes]) -> None:
        """Write one encoded message per channel of `channels` (from :meth:`channels`) at `step`.

        Parameters
        ----------
        channels : tuple
            From :meth:`channels`.
        step : int >= 0
            Sample index.
        data : sequence of bytes
            The messages, encoded as :func:`~gpcbench.log.encoding.encode_message` would, in
            the order of `channels`.
        """
        if len(data) != len(channels):
            raise ValueError(f"{len(data)} messages for {len(channels)} channels")
        self._write(channels, step, data)

    def _sink_error(self, record: logging.LogRecord) -> bool:
        # The SDK reports a failed write (a full disk) as a warning per message and carries on;
        # here it becomes an OSError at the next write, once, instead of a warning per message.
        if "error logging message" in record.getMessage():
            self._write_error = self._write_error or record.getMessage()
            return False
        return True

    def _write(self, channels: Iterable[tuple[str, Any]], step: int, data: Iterable[bytes]) -> None:
        if self._closed:
            raise RuntimeError(f"RunLogger for {self.path} is closed")
        if self._write_error is not None:
            raise OSError(f"{self.path}: cannot write ({self._write_error})")
        step = operator.index(step)
        if step < 0:
            raise ValueError(f"step must be >= 0, got {step}")
        # log_time = publish_time from the integer step, never an accumulated float.
        t_ns = self._start_ns + step * self._dt_ns
        counts, sink = self.message_counts, self._sink
        for (topic, channel), message in zip(channels, data, strict=True):
            channel.log(message, t_ns)
            counts[topic] += 1
            if sink is not None:
                sink(topic, t_ns, message)

    def log_time_ns(self, step: int) -> int:
        """Log time of sample `step` [ns]: ``start_ns + step * sample_time_ns``."""
        return self._start_ns + operator.index(step) * self._dt_ns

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
        self.log(event.name, step, event(self.log_time_ns(step), level, message, name, file, line))

    @property
    def start_ns(self) -> int:
        """Log time of step 0 [ns]: the run's wall-clock start, or 0 for simulated time."""
        return self._start_ns

    def close(self) -> None:
        """Write metadata and attachments, then the summary and footer; idempotent."""
        if self._closed:
            return
        self._closed = True
        _SINK_ERRORS.removeFilter(self._sink_error)
        try:
            self._writer.write_metadata(RUN_METADATA_NAME, {
                "sample_time_ns": str(self._dt_ns), "log_time_start_ns": str(self._start_ns),
                TOPICS_KEY: ",".join(self.message_counts), **self._metadata})
            for name, (media_type, data) in self._attachments.items():
                self._writer.attach(log_time=self._start_ns, create_time=self._start_ns, name=name,
                                    media_type=media_type, data=data)
        finally:
            try:
                self._writer.close()
            except Exception as exc:  # a full disk while finishing: the file cannot be whole
                raise OSError(f"{self.path}: cannot finish the file ({exc})") from None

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
