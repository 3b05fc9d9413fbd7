"""The data-section walk of :mod:`gpcbench.tools.check_mcap`: records, chunks, messages.

:class:`DataSection` holds what the walk over a file found (schemas, channels, message
counts and times, chunks, attachments, metadata) and checks each data-section record as it
comes: schema and channel definitions, strict JSON messages, chunk decompression, CRCs and
MessageIndex records, attachment CRCs and the data-section CRC. The summary checks and the
walk itself are in :mod:`gpcbench.tools.check_mcap`.
"""

from __future__ import annotations

import io
import json
import struct
import zlib
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import get_chunk_data_stream

from gpcbench.log.reader import describe_error

__all__ = ["DATA_RECORDS", "PREFIX", "SUMMARY_PARSERS", "SUMMARY_RECORDS", "ChunkInfo", "DataSection",
           "opcode_name", "parse_record"]

PREFIX = 9  # record opcode (1) + length (8)
_MESSAGE_HEADER = struct.Struct("<HIQQ")  # channel_id, sequence, log_time, publish_time
DATA_RECORDS = {Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.CHUNK,
                 Opcode.MESSAGE_INDEX, Opcode.ATTACHMENT, Opcode.METADATA}
SUMMARY_RECORDS = {Opcode.SCHEMA, Opcode.CHANNEL, Opcode.CHUNK_INDEX, Opcode.ATTACHMENT_INDEX,
                    Opcode.METADATA_INDEX, Opcode.STATISTICS, Opcode.SUMMARY_OFFSET}
SUMMARY_PARSERS: dict[int, type] = {Opcode.STATISTICS: Statistics, Opcode.CHUNK_INDEX: ChunkIndex,
                    Opcode.ATTACHMENT_INDEX: AttachmentIndex,
                    Opcode.METADATA_INDEX: MetadataIndex, Opcode.SUMMARY_OFFSET: SummaryOffset}


def opcode_name(opcode: int) -> str:
    """Return the name of a record opcode (``CHUNK``), or its hex value if unknown."""
    try:
        return Opcode(opcode).name
    except ValueError:
        return f"opcode 0x{opcode:02x}"


def parse_record(cls: Any, body: bytes) -> Any:
    """Parse a record body with the mcap record class ``cls`` (``Chunk``, ``Footer``, ...)."""
    return cls.read(ReadDataStream(io.BytesIO(body)))


def _reject_constant(token: str):
    raise ValueError(f"non-JSON constant {token}")


@dataclass
class ChunkInfo:
    """A chunk seen in the data section: where, its record, and what it holds."""

    offset: int
    length: int
    record: Chunk
    entries: dict[int, list[tuple[int, int]]]  # channel -> [(log_time, offset in chunk)]
    index_offsets: dict[int, int] = field(default_factory=dict)  # channel -> MessageIndex at
    index_length: int = 0
    damaged: bool = False  # could not be decompressed, or failed its CRC



class DataSection:
    """The facts collected while walking one MCAP file, and the data-section checks.

    Parameters
    ----------
    buf : bytes
        The whole file.
    """

    def __init__(self, buf: bytes) -> None:
        self.buf = buf
        self.problems: list[str] = []
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: Counter[int] = Counter()
        self.last_time: dict[int, int] = {}
        self.decreasing: Counter[int] = Counter()
        self.bad_json: dict[int, tuple[int, str]] = {}
        self.orphans: set[int] = set()
        self.times: list[int] = []  # [first, last] log time over the file
        self.chunks: dict[int, ChunkInfo] = {}
        self.attachments: dict[int, tuple[str, int]] = {}  # offset -> (name, record length)
        self.metadata: dict[int, tuple[str, int]] = {}
        self.summary: dict[int, list] = {opcode: [] for opcode in SUMMARY_PARSERS}
        self.summary_schemas: dict[int, Schema] = {}
        self.summary_channels: dict[int, Channel] = {}
        self.record_at: dict[int, int] = {}  # summary-section offset -> opcode

    def problem(self, text: str) -> None:
        """Record one problem (one line of the report)."""
        self.problems.append(text)

    def records(self, buf: bytes, start: int, where: str) -> Iterator[tuple[int, int, bytes]]:
        """Yield (offset, opcode, body) of the records in buf[start:]; report a truncated one."""
        pos, end = start, len(buf)
        while pos < end:
            if end - pos < PREFIX:
                self.problem(f"{where}: {end - pos} stray bytes at offset {pos}")
                return
            opcode = buf[pos]
            (length,) = struct.unpack_from("<Q", buf, pos + 1)
            if length > end - pos - PREFIX:
                self.problem(f"{where}: {opcode_name(opcode)} record at offset {pos} runs past the end "
                             f"({length} bytes; file truncated?)")
                return
            yield pos, opcode, buf[pos + PREFIX:pos + PREFIX + length]
            pos += PREFIX + length

    # -- the walk over the file -------------------------------------------------------------

    # -- data section -----------------------------------------------------------------------

    def data_record(self, offset: int, opcode: int, body: bytes) -> None:
        """Check one Schema, Channel, Message, Attachment or Metadata record."""
        if opcode == Opcode.SCHEMA:
            self.schema(parse_record(Schema, body), self.schemas)
        elif opcode == Opcode.CHANNEL:
            self.channel(parse_record(Channel, body), self.channels)
        elif opcode == Opcode.MESSAGE:
            self.message(body)
        elif opcode == Opcode.ATTACHMENT:
            self.attachment(offset, body)
        elif opcode == Opcode.METADATA:
            self.metadata[offset] = (parse_record(Metadata, body).name, PREFIX + len(body))

    def schema(self, schema: Schema, into: dict[int, Schema]) -> None:
        """Check and keep a Schema record (``into``: the data section's or the summary's)."""
        if schema.id == 0:
            self.problem(f"schema {schema.name!r} uses the reserved id 0")
            return
        known = into.get(schema.id)
        if known is not None and known != schema:
            self.problem(f"schema id {schema.id} redefined with different content")
        if known is None and into is self.schemas and schema.encoding == "jsonschema":
            try:
                json.loads(schema.data)
            except ValueError as exc:
                self.problem(f"schema {schema.id} ({schema.name}) is not valid JSON: "
                             f"{describe_error(exc)}")
        into[schema.id] = schema

    def channel(self, channel: Channel, into: dict[int, Channel]) -> None:
        """Check and keep a Channel record (``into``: the data section's or the summary's)."""
        if channel.schema_id != 0 and channel.schema_id not in self.schemas:
            self.problem(f"channel {channel.id} ({channel.topic}) uses schema {channel.schema_id} "
                         "before it is defined")
        known = into.get(channel.id)
        if known is not None and known != channel:
            self.problem(f"channel id {channel.id} redefined with different content")
        into[channel.id] = channel

    def message(self, body: bytes) -> tuple[int, int]:
        """Count one Message record and check its time and JSON; return (channel id, log time)."""
        channel_id, _, log_time, _ = _MESSAGE_HEADER.unpack_from(body, 0)
        channel = self.channels.get(channel_id)
        if channel is None and channel_id not in self.orphans:
            self.orphans.add(channel_id)
            self.problem(f"message on channel {channel_id} before its Channel record")
        self.counts[channel_id] += 1
        if log_time < self.last_time.get(channel_id, log_time):
            self.decreasing[channel_id] += 1
        self.last_time[channel_id] = log_time
        if not self.times:
            self.times = [log_time, log_time]
        elif log_time < self.times[0]:
            self.times[0] = log_time
        elif log_time > self.times[1]:
            self.times[1] = log_time
        if channel is not None and channel.message_encoding == "json":
            try:
                json.loads(body[_MESSAGE_HEADER.size:], parse_constant=_reject_constant)
            except ValueError as exc:
                count, first = self.bad_json.get(
                    channel_id, (0, f"log_time {log_time}: {describe_error(exc)}"))
                self.bad_json[channel_id] = (count + 1, first)
        return channel_id, log_time

    def attachment(self, offset: int, body: bytes) -> None:
        """Check an Attachment record's CRC and keep its name and length."""
        (name_length,) = struct.unpack_from("<I", body, 16)  # after log_time, create_time
        name = body[20:20 + name_length].decode("utf-8", "replace")
        (stored,) = struct.unpack_from("<I", body, len(body) - 4)
        if stored == 0:
            self.problem(f"attachment {name!r} has no CRC")
        elif zlib.crc32(body[:-4]) != stored:
            self.problem(f"attachment {name!r} at offset {offset} fails its CRC")
        self.attachments[offset] = (name, PREFIX + len(body))

    def chunk(self, offset: int, body: bytes) -> ChunkInfo:
        """Decompress a Chunk, check its size and CRC, and walk the records in it."""
        record = parse_record(Chunk, body)
        info = self.chunks[offset] = ChunkInfo(offset, PREFIX + len(body), record, {})
        where = f"chunk at offset {offset}"
        if record.compression not in ("", "zstd", "lz4"):
            self.problem(f"{where}: unknown compression {record.compression!r}")
            info.damaged = True
            return info
        try:
            stream, size = get_chunk_data_stream(record, validate_crc=False)
            data = stream.read(size) if size else b""
        except Exception as exc:
            self.problem(f"{where}: cannot decompress ({describe_error(exc)})")
            info.damaged = True
            return info
        if len(data) != record.uncompressed_size:
            self.problem(f"{where}: {len(data)} bytes after decompression, header says "
                         f"{record.uncompressed_size}")
        if record.uncompressed_crc == 0:
            self.problem(f"{where}: no CRC")
        elif zlib.crc32(data) != record.uncompressed_crc:
            self.problem(f"{where}: fails its CRC (data corrupted)")
            info.damaged = True  # the records inside cannot be trusted
            return info
        times = []
        for inner, opcode, inner_body in self.records(data, 0, where):
            try:
                if opcode == Opcode.MESSAGE:
                    channel_id, log_time = self.message(inner_body)
                    info.entries.setdefault(channel_id, []).append((log_time, inner))
                    times.append(log_time)
                elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                    self.data_record(offset, opcode, inner_body)
                else:
                    self.problem(f"{where}: {opcode_name(opcode)} record is not allowed in a chunk")
            except Exception as exc:
                self.problem(f"{where}: malformed {opcode_name(opcode)} record at {inner}: "
                             f"{describe_error(exc)}")
        span = (record.message_start_time, record.message_end_time)
        if times and (min(times), max(times)) != span:
            self.problem(f"{where}: message times [{min(times)}, {max(times)}] differ from the "
                         f"chunk's {list(span)}")
        return info

    def message_index(self, offset: int, body: bytes, chunk: ChunkInfo | None) -> None:
        """Check a MessageIndex record against the messages of the chunk before it."""
        index = parse_record(MessageIndex, body)
        if chunk is None:
            self.problem(f"MessageIndex at offset {offset} does not follow a chunk")
            return
        chunk.index_offsets[index.channel_id] = offset
        listed = sorted(chunk.entries.get(index.channel_id, []))
        if not chunk.damaged and sorted(index.records) != listed:
            self.problem(f"chunk at offset {chunk.offset}: MessageIndex of channel "
                         f"{index.channel_id} does not match the messages in the chunk")

    def finish_chunk(self, chunk: ChunkInfo) -> None:
        """Check that every channel with messages in the chunk has a MessageIndex."""
        if not chunk.index_offsets or chunk.damaged:
            return  # a file written without message indexes, or a chunk already reported
        for channel_id in sorted(chunk.entries.keys() - chunk.index_offsets.keys()):
            self.problem(f"chunk at offset {chunk.offset}: no MessageIndex for channel "
                         f"{channel_id}")

    def data_end(self, offset: int, record: DataEnd) -> None:
        """Check the data-section CRC in the DataEnd record."""
        if record.data_section_crc == 0:
            self.problem("data section has no CRC (DataEnd.data_section_crc = 0)")
        elif zlib.crc32(self.buf[:offset]) != record.data_section_crc:
            self.problem("data section fails its CRC (file corrupted)")

    def topic(self, channel_id: int) -> str:
        """Return a channel as text for problems: ``channel 3 (/state)``."""
        channel = self.channels.get(channel_id)
        return f"channel {channel_id} ({channel.topic})" if channel else f"channel {channel_id}"
