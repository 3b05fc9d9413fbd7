"""run.mcap reader: :func:`read_run` into numpy columns, checking every CRC on the way.

The file is streamed once (chunk and data-section CRCs checked by the mcap stream reader),
the summary CRC is checked from the footer, and each topic's JSON payloads are decoded in
batches into one column per field (:class:`RunData`). Topic schemas come from
:data:`gpcbench.log.topics.TOPICS`. Every failure is a :class:`~gpcbench.errors.RunLogError`
with a one-line message naming the file.

Examples
--------
>>> from pathlib import Path
>>> import gpcbench
>>> golden = Path(gpcbench.__file__).parents[1] / "tests" / "data" / "golden-run"
>>> read_run(golden).topics["/state"]["x"].shape
(50,)
"""

from __future__ import annotations

import array
import json
import math
import struct
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np
from mcap.records import Attachment, Channel, DataEnd, Message, Metadata
from mcap.stream_reader import StreamReader

from gpcbench._files import MAX_MCAP_BYTES, open_regular
from gpcbench.errors import RunLogError
from gpcbench.log.topics import DEFAULT_SKIPPED_TOPICS, TOPICS

__all__ = ["FOOTER_RECORD_SIZE", "MCAP_MAGIC", "RunData", "describe_error", "read_run",
           "run_file"]

MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Footer record: opcode (1) + length (8) + summary_start, summary_offset_start (8 + 8) + crc (4).
FOOTER_RECORD_SIZE = 29
#: The log file of a run directory, then of a plan directory.
RUN_FILES = ("run.mcap", "plan.mcap")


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


def read_run(path: str | Path, topics: Iterable[str] | None = None) -> RunData:
    """Read a run's run.mcap into numpy columns, checking every CRC on the way.

    Parameters
    ----------
    path : str or Path
        A run directory (its ``run.mcap``, or a plan directory's ``plan.mcap``), or an MCAP
        file written by :class:`~gpcbench.log.RunLogger`.
    topics : iterable of str, optional
        Topics to decode into columns; default every topic except ``/log`` (always read into
        ``events``) and :data:`DEFAULT_SKIPPED_TOPICS`.

    Returns
    -------
    RunData

    Raises
    ------
    RunLogError
        The path is missing (or a directory without a run file), the file is empty, not
        MCAP, truncated (no footer: the writer never finished), fails a CRC, or a requested
        topic has no channel. The message is one line and names the file.

    Examples
    --------
    >>> from pathlib import Path
    >>> import gpcbench
    >>> run_dir = Path(gpcbench.__file__).parents[1] / "tests" / "data" / "golden-run"
    >>> run = read_run(run_dir)  # the directory, or run_dir / "run.mcap"
    >>> run.topics["/tracking/error"]["position"].shape, run.metadata["gpcbench.run"]["name"]
    ((50,), 'golden-run')
    """
    path = run_file(path)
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
        schema = _schema(topic)
        parts.setdefault(channel_id, []).append(_columns(_decode_packed(packed, ends), schema))
        return True

    try:
        # Streamed from disk: a 10-minute run.mcap is ~25 MB that need not be held.
        fh, _ = open_regular(path, MAX_MCAP_BYTES, "MCAP", RunLogError)
        with fh:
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
    fh, _ = open_regular(path, MAX_MCAP_BYTES, "MCAP", RunLogError)
    with fh:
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
    # A topic the file was written for but has no message on has no channel (the writer
    # declares a channel with its first message): it reads back as empty columns.
    declared = set(filter(None, metadata.get("gpcbench.run", {}).get("topics", "").split(",")))
    declared &= set(TOPICS)
    if topics is None:
        wanted = (present | declared) - set(DEFAULT_SKIPPED_TOPICS) - {"/log"}
    else:
        wanted = set(topics)
        missing = sorted(wanted - present - declared)
        if missing:
            raise RunLogError(f"{path}: no channel for topic(s) {', '.join(missing)}; "
                              f"the file has {', '.join(sorted(present))}")
    data = RunData(metadata=metadata, attachments=attachments)
    for channel_id, topic in channel_topics.items():
        if topic not in wanted and topic != "/log":
            continue
        # pop: each topic's payloads are freed once decoded (peak memory of long runs).
        times, packed, ends = raw.pop(channel_id, (array.array("q"), bytearray(b"["), array.array("Q")))
        schema = _schema(topic)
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
            data.log_time_ns[topic] = np.frombuffer(times, dtype=np.int64).copy()
    for topic in sorted(wanted - set(data.topics)):  # declared, without a message
        data.topics[topic] = _empty_columns(_schema(topic).get("properties", {}), "")
        data.log_time_ns[topic] = np.empty(0, dtype=np.int64)
    return data


def run_file(path: str | Path) -> Path:
    """Return the MCAP file of a run: ``path`` itself, or the run file in a directory.

    Parameters
    ----------
    path : str or Path
        A run or plan directory, or an MCAP file.

    Returns
    -------
    Path
        ``path/run.mcap`` for a directory (``path/plan.mcap`` in a plan directory), else
        ``path``; :func:`read_run` then says if the file is missing
        (``<dir>/run.mcap: no such file``).
    """
    path = Path(path)
    if not path.is_dir():
        return path
    for name in RUN_FILES:
        if (path / name).exists():
            return path / name
    return path / RUN_FILES[0]


def describe_error(exc: BaseException) -> str:
    """Return an exception as one short line, for error messages about damaged files.

    Parameters
    ----------
    exc : BaseException
        The exception.

    Returns
    -------
    str
        Its text with whitespace collapsed, at most 160 characters.

    Examples
    --------
    >>> describe_error(ValueError("bad  value"))
    'bad value'
    """
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 160 else text[:157] + "..."


def _check_mcap_file(path: Path) -> int:
    """Size of ``path`` after checking it is a finished MCAP file (magic at both ends)."""
    fh, size = open_regular(path, MAX_MCAP_BYTES, "MCAP", RunLogError)
    try:
        with fh:
            head = fh.read(len(MCAP_MAGIC))
            if size >= 2 * len(MCAP_MAGIC) + FOOTER_RECORD_SIZE:
                fh.seek(size - len(MCAP_MAGIC))
            tail = fh.read(len(MCAP_MAGIC))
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


def _schema(topic: str) -> dict:
    known = TOPICS.get(topic)
    return known.schema if known is not None else {}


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
    """Decode the JSON messages packed by :func:`_read_records` as one array.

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


_Raw = dict[int, tuple[array.array, bytearray, array.array]]


def _read_records(stream: IO[bytes], keep: Callable[[str], bool] | None = None,
                  flush: Callable[[int, str, bytearray, array.array], bool] | None = None,
                  ) -> tuple[_Raw, dict[int, str], dict[str, dict[str, str]], dict[str, bytes]]:
    """One stream pass: messages per channel, channel topics, metadata, attachments.

    The stream reader checks every chunk CRC and the data-section CRC, and raises on a record
    that runs past the end of the file or a stream that ends before the footer. With
    ``keep(topic) -> bool``, only the messages of kept topics are collected (a message
    whose channel record has not been seen yet is kept).
    """
    dropped: set[int] = set()
    # Per channel: log times (int64, not an int object each), the payloads packed as
    # "[p0,p1,..." (no object per message: a 10-minute run holds ~240k of them) and the offset
    # past each payload.
    raw: _Raw = {}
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
                entry = raw[record.channel_id] = (array.array("q"), bytearray(b"["), array.array("Q"))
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
