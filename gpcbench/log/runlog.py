"""run.mcap: the writer every experiment logs through, and the reader reports use.

Every channel is JSON (message encoding ``json``) with a JSON Schema (schema encoding
``jsonschema``), the Foxglove ones too (``foxglove.FrameTransform``, ``foxglove.SceneUpdate``,
``foxglove.Log`` under their official names). Files are zstd-chunked with chunk, data-section
and summary CRCs, and carry one metadata record ``gpcbench.run`` plus the attachments the
caller gives (normally ``config.yaml``).

Time is simulated time from step 0: ``log_time = publish_time = step * dt_ns`` with
``dt_ns = round(sample_time * 1e9)``, an integer product and never an accumulated float;
``sequence = step``. Non-finite floats (NaN, ±inf) are written as JSON ``null`` (``NaN`` is not
JSON, and JavaScript readers such as Foxglove reject it); :func:`read_run` maps ``null`` back
to NaN.

Examples
--------
>>> with RunLogger(path, sample_time=0.02, metadata={"seed": "0"}) as log:  # doctest: +SKIP
...     log.log("/tracking/error", 0, {"t": 0.0, "ex": 0.0, "ez": 0.0, "epsi": 0.0,
...                                    "position": 0.0, "rotation": 0.0})
>>> read_run(path).topics["/tracking/error"]["position"]                    # doctest: +SKIP
array([0.])
"""

from __future__ import annotations

import array
import json
import math
import operator
import struct
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.records import Attachment, Channel, DataEnd, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from gpcbench.errors import RunLogError
from gpcbench.log import scene

__all__ = ["TOPICS", "DEFAULT_SKIPPED_TOPICS", "LOG_LEVELS", "RUN_METADATA_NAME", "RunLogger",
           "RunData", "encode_message", "read_run"]

#: Name of the metadata record holding the run's key/value metadata.
RUN_METADATA_NAME = "gpcbench.run"

#: Topics :func:`read_run` skips unless asked for (large, and only for the 3D panel).
DEFAULT_SKIPPED_TOPICS = ("/tf", "/robot/scene")

#: ``foxglove.Log`` levels by name (``log_event`` also takes the integers 0..5).
LOG_LEVELS = {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "WARN": 3, "ERROR": 4,
              "FATAL": 5, "CRITICAL": 5}

MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Footer record: opcode (1) + length (8) + summary_start, summary_offset_start (8 + 8) + crc (4).
FOOTER_RECORD_SIZE = 29


# --- Schemas -------------------------------------------------------------------------------

#: Fields of the gpcbench topics. Numbers may be null: a non-finite value, or "does not apply"
#: (PSD has no cost; a stage that did not run has no time).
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
}
_PER_DRIVE = {"q", "dq", "applied", "commanded", "saturated"}  # one value per drive
_BOOLEAN = {"saturated", "deadline_miss"}
_STAGES = ("composition", "linearization", "discretization", "prediction", "solve", "observer")
_NUMBER = {"type": ["number", "null"]}

#: topic -> (schema name, description, fields after "t")
_GPCBENCH_TOPICS = {
    "/reference": ("gpcbench.Reference", "Reference trajectory sample",
                   "x z psi vx vz omega ax az alpha"),
    "/state": ("gpcbench.State", "True plant state", "x z psi vx vz omega q dq"),
    "/measurement": ("gpcbench.Measurement", "Encoder drive positions and their forward kinematics",
                     "q x z psi fk_residual consistency_residual"),
    "/estimate": ("gpcbench.Estimate", "Observer estimate", "x z psi vx vz omega ax az alpha"),
    "/control/drive_force": ("gpcbench.DriveForce", "Drive forces",
                             "applied commanded saturated internal_force"),
    "/tracking/error": ("gpcbench.TrackingError", "Reference minus true platform pose",
                        "ex ez epsi position rotation"),
    "/controller/stats": ("gpcbench.ControllerStats", "Controller cost and timing",
                          "cost step_time_us deadline_miss stages"),
}


def _field_schema(name: str) -> dict:
    if name == "stages":
        stages = {stage: {**_NUMBER, "description": f"{stage} [us]"} for stage in _STAGES}
        return {"type": "object", "description": _FIELDS[name], "properties": stages,
                "required": list(_STAGES)}
    value = {"type": "boolean"} if name in _BOOLEAN else _NUMBER
    if name in _PER_DRIVE:
        return {"type": "array", "items": value, "minItems": 4, "maxItems": 4,
                "description": _FIELDS[name]}
    return {**value, "description": _FIELDS[name]}


def _message_schema(title: str, description: str, fields: str) -> dict:
    properties = {name: _field_schema(name) for name in ("t", *fields.split())}
    return {"title": title, "description": description, "type": "object",
            "properties": properties, "required": list(properties)}


#: topic -> (schema name, JSON Schema) of every channel in run.mcap, in registration order.
TOPICS: dict[str, tuple[str, dict]] = {
    **{topic: (title, _message_schema(title, description, fields))
       for topic, (title, description, fields) in _GPCBENCH_TOPICS.items()},
    "/log": ("foxglove.Log", scene.LOG_SCHEMA),
    "/tf": ("foxglove.FrameTransform", scene.FRAME_TRANSFORM_SCHEMA),
    "/robot/scene": ("foxglove.SceneUpdate", scene.SCENE_UPDATE_SCHEMA),
}

_SCHEMA_DATA = {topic: json.dumps(schema, separators=(",", ":")).encode()
                for topic, (_, schema) in TOPICS.items()}


# --- Encoding ------------------------------------------------------------------------------

def _to_builtin(obj):
    # Only called for what json cannot encode itself (np.float64 is a float and never gets here).
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"Object of type {type(obj).__name__} is not JSON serializable")


def _finite(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _finite(obj.tolist())
    if isinstance(obj, np.generic):
        return _finite(obj.item())
    return obj


_ENCODER = json.JSONEncoder(allow_nan=False, separators=(",", ":"), default=_to_builtin)


def encode_message(message) -> bytes:
    """Compact JSON bytes of a message; NaN and ±inf become ``null``.

    Parameters
    ----------
    message : dict
        Python and numpy scalars, lists, tuples, ndarrays and nested dicts.

    Returns
    -------
    bytes
        UTF-8 JSON that strict parsers (JavaScript ``JSON.parse``) accept.

    Notes
    -----
    The common all-finite message is encoded in one pass by the C encoder
    (``allow_nan=False``); only a message holding a non-finite float is walked in Python, to
    replace those values, and encoded again.
    """
    try:
        return _ENCODER.encode(message).encode()
    except ValueError:
        return _ENCODER.encode(_finite(message)).encode()


# --- Writer --------------------------------------------------------------------------------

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

    Notes
    -----
    All channels of :data:`TOPICS` are registered up front, so every file has the same
    channel set whatever was logged. :meth:`close` (also run by ``__exit__``, whether or not
    an exception is propagating) writes metadata and attachments, then the summary and
    footer, so even a failed run leaves a file that indexed readers open.
    """

    def __init__(self, path, *, sample_time: float, metadata: Mapping[str, str],
                 attachments: Mapping[str, tuple[str, bytes]] | None = None,
                 chunk_size: int = 256 * 1024, library: str = "gpcbench") -> None:
        dt = float(sample_time)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"sample_time must be a finite number > 0 [s], got {sample_time!r}")
        self._dt_ns = round(dt * 1e9)
        if self._dt_ns < 1:
            raise ValueError(f"sample_time ({sample_time} s) is below 1 ns")
        self._metadata = _check_metadata(metadata)
        self._attachments = _check_attachments(attachments or {})
        self.path = Path(path)
        self.message_counts: dict[str, int] = dict.fromkeys(TOPICS, 0)
        self._closed = False
        self._file = open(self.path, "wb")  # closed by close()
        try:
            self._writer = Writer(self._file, chunk_size=chunk_size, enable_crcs=True,
                                  compression=CompressionType.ZSTD, enable_data_crcs=True)
            self._writer.start(profile="", library=library)
            self._channel_ids: dict[str, int] = {}
            for topic, (name, _) in TOPICS.items():
                schema_id = self._writer.register_schema(
                    name=name, encoding=SchemaEncoding.JSONSchema, data=_SCHEMA_DATA[topic])
                self._channel_ids[topic] = self._writer.register_channel(
                    topic=topic, message_encoding=MessageEncoding.JSON, schema_id=schema_id)
        except BaseException:
            self._closed = True
            self._file.close()
            raise

    @property
    def sample_time_ns(self) -> int:
        """Sample time [ns] used for every log time."""
        return self._dt_ns

    def log(self, topic: str, step: int, message: dict) -> None:
        """Write one message at ``step * sample_time``.

        Parameters
        ----------
        topic : str
            One of :data:`TOPICS`.
        step : int >= 0
            Sample index; also the message sequence number.
        message : dict
            JSON-ready dict (numpy scalars and arrays allowed; non-finite floats become null).
        """
        channel_id, step = self._channel_and_step(topic, step)
        try:
            data = encode_message(message)
        except TypeError as exc:
            raise TypeError(f"{topic} step {step}: {exc}") from None
        self._write(topic, channel_id, step, data)

    def log_encoded(self, topic: str, step: int, data: bytes) -> None:
        """Write one message that is already JSON bytes (see :meth:`log`).

        For the per-step messages formatted from a template
        (:func:`gpcbench.log.scene.dynamic_scene_json`); ``data`` must be what
        :func:`encode_message` would give for the message.
        """
        channel_id, step = self._channel_and_step(topic, step)
        self._write(topic, channel_id, step, data)

    def _channel_and_step(self, topic: str, step: int) -> tuple[int, int]:
        """The channel of ``topic`` and ``step`` as an int, after the checks both log paths share."""
        channel_id = self._channel_ids.get(topic)
        if channel_id is None:
            raise ValueError(f"unknown topic {topic!r}; expected one of {', '.join(TOPICS)}")
        if self._closed:
            raise RuntimeError(f"RunLogger for {self.path} is closed")
        step = operator.index(step)
        if step < 0:
            raise ValueError(f"step must be >= 0, got {step}")
        return channel_id, step

    def _write(self, topic: str, channel_id: int, step: int, data: bytes) -> None:
        # log_time = publish_time from the integer step, never an accumulated float.
        t_ns = step * self._dt_ns
        self._writer.add_message(channel_id, log_time=t_ns, data=data, publish_time=t_ns,
                                 sequence=step)
        self.message_counts[topic] += 1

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
        if isinstance(level, str):
            value = LOG_LEVELS.get(level.upper())
        else:
            value = operator.index(level) if 0 <= operator.index(level) <= 5 else None
        if value is None:
            raise ValueError(f"log level must be 0..5 or one of {', '.join(LOG_LEVELS)}, "
                             f"got {level!r}")
        sec, nsec = divmod(operator.index(step) * self._dt_ns, 1_000_000_000)
        self.log("/log", step, {"timestamp": {"sec": sec, "nsec": nsec}, "level": value,
                                "message": str(message), "name": str(name), "file": str(file),
                                "line": int(line)})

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

    def __exit__(self, exc_type, exc, tb) -> None:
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


# --- Reader --------------------------------------------------------------------------------

@dataclass
class RunData:
    """Everything :func:`read_run` read from one run.mcap.

    Attributes
    ----------
    topics : dict of str to dict of str to ndarray
        Per topic, one column per field: numbers (n,) float (null -> NaN), lists (n, k),
        booleans as bool arrays, nested objects flattened (``"stages.solve"``).
    log_time_ns : dict of str to (n,) int64 ndarray
        Log times of the same messages [ns].
    metadata : dict of str to dict of str to str
        Metadata records by name (``"gpcbench.run"``).
    attachments : dict of str to bytes
        Attachments by name (``"config.yaml"``).
    events : list of dict
        The ``/log`` messages (``foxglove.Log``) in log-time order.
    """

    topics: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    log_time_ns: dict[str, np.ndarray] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    events: list[dict] = field(default_factory=list)


def read_run(path, topics: Iterable[str] | None = None) -> RunData:
    """Read run.mcap into numpy columns, checking every CRC on the way.

    Parameters
    ----------
    path : str or Path
        A run.mcap written by :class:`RunLogger`.
    topics : iterable of str, optional
        Topics to decode into columns; default every topic except ``/log`` (always read into
        ``events``) and :data:`DEFAULT_SKIPPED_TOPICS`.

    Returns
    -------
    RunData

    Raises
    ------
    RunLogError
        The file is missing, empty, not MCAP, truncated (no footer: the writer never
        finished), fails a CRC, or a requested topic has no channel. The message is one line
        and names the file.
    """
    path = Path(path)
    size = _check_mcap_file(path)
    requested = None if topics is None else set(topics)

    def keep(topic: str) -> bool:
        # Payloads of topics that will not be decoded are not held (the 3D scene is most
        # of a long run's bytes); every record is still parsed and CRC-checked.
        if topic == "/log":
            return True
        if requested is None:
            return topic not in DEFAULT_SKIPPED_TOPICS
        return topic in requested

    # Column parts per channel, decoded DECODE_BATCH messages at a time while the stream is read,
    # so that a long run's payloads are never all held at once.
    parts: dict[int, list[dict[str, np.ndarray]]] = {}

    def flush(channel_id: int, topic: str, packed: bytearray, ends: array.array) -> bool:
        if topic == "/log":
            return False  # events stay whole: they are few and kept as dicts
        schema = TOPICS.get(topic, ("", {}))[1]
        parts.setdefault(channel_id, []).append(_columns(_decode_packed(packed, ends), schema))
        return True

    try:
        # Streamed from disk: a 10-minute run.mcap is ~25 MB that need not be held.
        with open(path, "rb") as fh:
            raw, channel_topics, metadata, attachments = _read_records(fh, keep, flush)
    except RunLogError:
        raise
    except ValueError as exc:
        if isinstance(exc, json.JSONDecodeError):
            raise RunLogError(f"{path}: a message is not valid JSON ({describe_error(exc)})") from exc
        raise RunLogError(f"{path}: unreadable MCAP file ({describe_error(exc)})") from exc
    except Exception as exc:  # whatever a damaged file makes the parser raise
        raise RunLogError(f"{path}: unreadable MCAP file ({describe_error(exc)})") from exc
    # The mcap reader does not check the summary CRC.
    with open(path, "rb") as fh:
        fh.seek(size - len(MCAP_MAGIC) - FOOTER_RECORD_SIZE + 9)
        summary_start, _, summary_crc = struct.unpack("<QQI", fh.read(20))
        summary = b""
        if summary_start and summary_crc and summary_start < size:
            fh.seek(summary_start)
            summary = fh.read(size - 12 - summary_start)
    if summary_start and summary_crc and zlib.crc32(summary) != summary_crc:
        raise RunLogError(f"{path}: summary section fails its CRC (file corrupted)")
    del summary

    present = set(channel_topics.values())
    if topics is None:
        wanted = present - set(DEFAULT_SKIPPED_TOPICS) - {"/log"}
    else:
        wanted = set(topics)
        missing = sorted(wanted - present)
        if missing:
            raise RunLogError(f"{path}: no channel for topic(s) {', '.join(missing)}; "
                              f"the file has {', '.join(sorted(present))}")
    data = RunData(metadata=metadata, attachments=attachments)
    for channel_id, topic in channel_topics.items():
        if topic not in wanted and topic != "/log":
            continue
        # pop: each topic's payloads are freed once decoded (peak memory of long runs).
        times, packed, ends = raw.pop(channel_id, ([], bytearray(b"["), array.array("Q")))
        schema = TOPICS.get(topic, ("", {}))[1]
        try:
            if topic == "/log":
                data.events = _decode_packed(packed, ends)
                columns = _columns(data.events, schema) if topic in wanted else None
            else:
                if ends or channel_id not in parts:
                    flush(channel_id, topic, packed, ends)
                columns = _concat_columns(parts.pop(channel_id))
        except ValueError as exc:
            raise RunLogError(f"{path}: a {topic} message is not valid JSON "
                              f"({describe_error(exc)})") from exc
        del packed, ends
        if topic in wanted and columns is not None:
            data.topics[topic] = columns
            data.log_time_ns[topic] = np.array(times, dtype=np.int64)
    return data


def describe_error(exc: BaseException) -> str:
    """An exception as one short line, for error messages about damaged files."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 160 else text[:157] + "..."


def _check_mcap_file(path: Path) -> int:
    """Size of ``path`` after checking it is a finished MCAP file (magic at both ends)."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(len(MCAP_MAGIC))
            if size >= 2 * len(MCAP_MAGIC) + FOOTER_RECORD_SIZE:
                fh.seek(size - len(MCAP_MAGIC))
            tail = fh.read(len(MCAP_MAGIC))
    except FileNotFoundError:
        raise RunLogError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise RunLogError(f"{path}: is a directory, expected run.mcap") from None
    except OSError as exc:
        raise RunLogError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if size == 0:
        raise RunLogError(f"{path}: file is empty")
    if head != MCAP_MAGIC:
        raise RunLogError(f"{path}: not an MCAP file (bad magic)")
    if size < 2 * len(MCAP_MAGIC) + FOOTER_RECORD_SIZE or tail != MCAP_MAGIC:
        raise RunLogError(f"{path}: truncated MCAP file (no footer; the writer did not finish)")
    return size


#: Messages decoded into Python objects at a time: a 10-minute run has 30 000 per topic, and
#: holding them all as dicts at once would double the reader's peak memory.
DECODE_BATCH = 4096


def _concat_columns(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Join column parts decoded batch by batch (a field a batch lacks is NaN there)."""
    if len(parts) == 1:
        return parts[0]
    keys = list(dict.fromkeys(k for p in parts for k in p))
    out = {}
    for key in keys:
        like = next(p[key] for p in parts if key in p)
        pieces = []
        for p in parts:
            if key in p:
                pieces.append(p[key])
            else:
                n = len(next(iter(p.values()))) if p else 0
                pieces.append(np.full((n, *like.shape[1:]), np.nan))
        out[key] = np.concatenate(pieces)
    return out


def _decode_packed(packed: bytearray, ends: array.array) -> list:
    """The JSON messages packed by :func:`_read_records`, decoded as one array.

    ``packed`` is ``[m0,m1,...,`` (each payload followed by a comma) and ``ends[i]`` the
    offset just past payload i. One ``json.loads`` of the whole array gives the same values
    as decoding each payload; if that fails or the count differs (a payload that is not one
    JSON value), each payload is decoded alone so that the error names the bad one.
    """
    if not ends:
        return []
    packed[-1:] = b"]"
    try:
        messages = json.loads(packed)
        if isinstance(messages, list) and len(messages) == len(ends):
            return messages
    except ValueError:
        pass
    starts = [1, *(e + 1 for e in ends[:-1])]
    return [json.loads(bytes(packed[a:b])) for a, b in zip(starts, ends, strict=True)]


def _read_records(stream, keep=None, flush=None):
    """One stream pass: messages per channel, channel topics, metadata, attachments.

    The stream reader checks every chunk CRC and the data-section CRC, and raises on a record
    that runs past the end of the file or a stream that ends before the footer. With
    ``keep(topic) -> bool``, only the messages of kept topics are collected (a message
    whose channel record has not been seen yet is kept).
    """
    dropped: set[int] = set()
    # Per channel: log times, the payloads packed as "[p0,p1,..." (no object per message:
    # a 10-minute run holds ~240k of them) and the offset past each payload.
    raw: dict[int, tuple[list[int], bytearray, array.array]] = {}
    channel_topics: dict[int, str] = {}
    metadata: dict[str, dict[str, str]] = {}
    attachments: dict[str, bytes] = {}
    saw_data_end = False
    for record in StreamReader(stream, validate_crcs=True).records:
        if isinstance(record, Message):
            if record.channel_id in dropped:
                continue
            entry = raw.get(record.channel_id)
            if entry is None:
                entry = raw[record.channel_id] = ([], bytearray(b"["), array.array("Q"))
            entry[0].append(record.log_time)
            packed = entry[1]
            packed += record.data
            entry[2].append(len(packed))
            packed += b","
            if flush is not None and len(entry[2]) >= DECODE_BATCH:
                topic = channel_topics.get(record.channel_id, "")
                if flush(record.channel_id, topic, packed, entry[2]):
                    raw[record.channel_id] = (entry[0], bytearray(b"["), array.array("Q"))
        elif isinstance(record, Channel):
            channel_topics[record.id] = record.topic
            if keep is not None and not keep(record.topic):
                dropped.add(record.id)
        elif isinstance(record, Metadata):
            metadata[record.name] = dict(record.metadata)
        elif isinstance(record, Attachment):
            attachments[record.name] = bytes(record.data)
        elif isinstance(record, DataEnd):
            saw_data_end = True
    # Without a DataEnd record the stream reader had no data-section CRC to check.
    if not saw_data_end:
        raise RunLogError("no DataEnd record")
    return raw, channel_topics, metadata, attachments


def _columns(messages: list[dict], schema: dict, prefix: str = "") -> dict[str, np.ndarray]:
    props = schema.get("properties", {})
    if not messages:
        return _empty_columns(props, prefix)
    # Schema order first, then anything extra the messages carry.
    keys = dict.fromkeys(props)
    keys.update(dict.fromkeys(k for m in messages for k in m))
    out: dict[str, np.ndarray] = {}
    for key in keys:
        values = [m.get(key) for m in messages]
        if any(isinstance(v, dict) for v in values):
            nested = [v if isinstance(v, dict) else {} for v in values]
            out.update(_columns(nested, props.get(key, {}), f"{prefix}{key}."))
        else:
            out[prefix + key] = _column(values)
    return out


def _column(values: list) -> np.ndarray:
    sample = next((v for v in values if v is not None), None)
    try:
        if sample is None:
            return np.full(len(values), np.nan)
        if isinstance(sample, bool):
            bools = all(isinstance(v, bool) for v in values)
            return np.array(values, dtype=bool if bools else float)
        if isinstance(sample, int | float):
            return np.array(values, dtype=float)
        if isinstance(sample, list):
            if sample and all(isinstance(v, list) and v and all(isinstance(x, bool) for x in v)
                              for v in values):
                return np.array(values, dtype=bool)
            # A missing list (null) becomes a row of NaN.
            width = len(sample)
            return np.array([[math.nan] * width if v is None else v for v in values], dtype=float)
    except (TypeError, ValueError):
        pass  # ragged lists, or strings among numbers: keep the Python objects
    out = np.empty(len(values), dtype=object)
    for i, value in enumerate(values):  # one by one: equal-length lists must not broadcast
        out[i] = value
    return out


def _empty_columns(props: dict, prefix: str) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for key, spec in props.items():
        kind = spec.get("type")
        if kind == "object":
            out.update(_empty_columns(spec.get("properties", {}), f"{prefix}{key}."))
        elif kind == "array":
            boolean = spec.get("items", {}).get("type") == "boolean"
            out[prefix + key] = np.empty((0, spec.get("minItems", 0)),
                                         dtype=bool if boolean else float)
        else:
            out[prefix + key] = np.empty(0, dtype=bool if kind == "boolean" else float)
    return out
