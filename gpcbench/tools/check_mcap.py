"""Structural checker for run.mcap files, modelled on the Go CLI's ``mcap doctor``.

Usage::

    python -m gpcbench.tools.check_mcap FILE... [--expect-topics /state,/tf]

Prints ``FILE: OK (...)`` or one ``FILE: problem`` line per problem, and exits 1 if any file
has a problem. :func:`check_mcap` is the library form.

What is checked, walking every record of the file itself (not through a reader that may skip
what it does not need):

* magic at both ends, Header first, DataEnd, Footer, no trailing bytes, no record running
  past the end of the file (truncation);
* CRCs: every chunk (and that it has one), every attachment, the data section and the
  summary section (and that both were written: gpcbench always enables them);
* chunks: decompression, uncompressed size, message times equal to the chunk's range, only
  Schema/Channel/Message records inside, MessageIndex records equal to the messages in it;
* schemas and channels: defined before use, ids not redefined differently, summary copies
  equal, jsonschema bodies that parse;
* messages: every ``json`` message parses as strict JSON (no ``NaN``/``Infinity`` tokens),
  log times non-decreasing per channel;
* summary: Statistics present and equal to what the file holds (message counts per channel,
  first/last log time, record counts); ChunkIndex, AttachmentIndex, MetadataIndex and
  SummaryOffset records pointing at what they describe;
* content: at least one metadata record and one attachment, and every expected topic has a
  channel with messages.
"""

from __future__ import annotations

import argparse
import io
import json
import struct
import sys
import zlib
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import get_chunk_data_stream

from gpcbench.log.reader import MCAP_MAGIC, describe_error

__all__ = ["check_mcap", "main"]

#: At most this many problems are listed per file; the rest are counted.
MAX_PROBLEMS = 50

_PREFIX = 9  # record opcode (1) + length (8)
_MESSAGE_HEADER = struct.Struct("<HIQQ")  # channel_id, sequence, log_time, publish_time
_DATA_RECORDS = {Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.CHUNK,
                 Opcode.MESSAGE_INDEX, Opcode.ATTACHMENT, Opcode.METADATA}
_SUMMARY_RECORDS = {Opcode.SCHEMA, Opcode.CHANNEL, Opcode.CHUNK_INDEX, Opcode.ATTACHMENT_INDEX,
                    Opcode.METADATA_INDEX, Opcode.STATISTICS, Opcode.SUMMARY_OFFSET}
_SUMMARY_PARSERS: dict[int, type] = {Opcode.STATISTICS: Statistics, Opcode.CHUNK_INDEX: ChunkIndex,
                    Opcode.ATTACHMENT_INDEX: AttachmentIndex,
                    Opcode.METADATA_INDEX: MetadataIndex, Opcode.SUMMARY_OFFSET: SummaryOffset}


def _name(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f"opcode 0x{opcode:02x}"


def _parse(cls, body: bytes):
    return cls.read(ReadDataStream(io.BytesIO(body)))


def _reject_constant(token: str):
    raise ValueError(f"non-JSON constant {token}")


@dataclass
class _Chunk:
    offset: int
    length: int
    record: Chunk
    entries: dict[int, list[tuple[int, int]]]  # channel -> [(log_time, offset in chunk)]
    index_offsets: dict[int, int] = field(default_factory=dict)  # channel -> MessageIndex at
    index_length: int = 0
    damaged: bool = False  # could not be decompressed, or failed its CRC


class _Checker:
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
        self.chunks: dict[int, _Chunk] = {}
        self.attachments: dict[int, tuple[str, int]] = {}  # offset -> (name, record length)
        self.metadata: dict[int, tuple[str, int]] = {}
        self.summary: dict[int, list] = {opcode: [] for opcode in _SUMMARY_PARSERS}
        self.summary_schemas: dict[int, Schema] = {}
        self.summary_channels: dict[int, Channel] = {}
        self.record_at: dict[int, int] = {}  # summary-section offset -> opcode

    def problem(self, text: str) -> None:
        self.problems.append(text)

    def records(self, buf: bytes, start: int, where: str) -> Iterator[tuple[int, int, bytes]]:
        """(offset, opcode, body) of the records in buf[start:]; reports a truncated one."""
        pos, end = start, len(buf)
        while pos < end:
            if end - pos < _PREFIX:
                self.problem(f"{where}: {end - pos} stray bytes at offset {pos}")
                return
            opcode = buf[pos]
            (length,) = struct.unpack_from("<Q", buf, pos + 1)
            if length > end - pos - _PREFIX:
                self.problem(f"{where}: {_name(opcode)} record at offset {pos} runs past the end "
                             f"({length} bytes; file truncated?)")
                return
            yield pos, opcode, buf[pos + _PREFIX:pos + _PREFIX + length]
            pos += _PREFIX + length

    # -- the walk over the file -------------------------------------------------------------

    def run(self) -> None:
        buf = self.buf
        if not buf.startswith(MCAP_MAGIC):
            self.problem("not an MCAP file (bad magic at start)")
            return
        if not buf.endswith(MCAP_MAGIC):
            self.problem("no magic at end of file: truncated, or the writer never finished")
        pos = len(MCAP_MAGIC)
        in_summary = False
        data_end_at = footer_at = None
        chunk: _Chunk | None = None  # the chunk whose MessageIndex records may follow
        for offset, opcode, body in self.records(buf, pos, "file"):
            pos = offset + _PREFIX + len(body)
            if offset == len(MCAP_MAGIC):
                if opcode != Opcode.HEADER:
                    self.problem(f"first record is {_name(opcode)}, not HEADER")
                continue
            if chunk is not None and opcode != Opcode.MESSAGE_INDEX:
                chunk.index_length = offset - (chunk.offset + chunk.length)
                self.finish_chunk(chunk)
                chunk = None
            try:
                if opcode == Opcode.FOOTER:
                    footer_at = offset
                    self.footer(offset, _parse(Footer, body), data_end_at)
                    break
                if in_summary:
                    if opcode in _SUMMARY_RECORDS:
                        self.record_at[offset] = opcode
                        self.summary_record(opcode, body)
                    else:
                        self.problem(f"{_name(opcode)} record at offset {offset} in the summary")
                elif opcode == Opcode.DATA_END:
                    data_end_at, in_summary = offset, True
                    self.data_end(offset, _parse(DataEnd, body))
                elif opcode not in _DATA_RECORDS:
                    self.problem(f"{_name(opcode)} record at offset {offset} in the data section")
                elif opcode == Opcode.CHUNK:
                    chunk = self.chunk(offset, body)
                elif opcode == Opcode.MESSAGE_INDEX:
                    self.message_index(offset, body, chunk)
                else:
                    self.data_record(offset, opcode, body)
            except Exception as exc:  # a damaged record body: report it and go on
                self.problem(f"malformed {_name(opcode)} record at offset {offset}: "
                             f"{describe_error(exc)}")
        if footer_at is None:
            self.problem("no Footer record (file truncated)")
        elif buf[pos:] != MCAP_MAGIC:
            self.problem(f"{len(buf) - pos} bytes after the Footer instead of the closing magic")
        if data_end_at is None:
            self.problem("no DataEnd record")
        self.check_content()
        if any(self.summary.values()):
            self.check_summary()

    # -- data section -----------------------------------------------------------------------

    def data_record(self, offset: int, opcode: int, body: bytes) -> None:
        if opcode == Opcode.SCHEMA:
            self.schema(_parse(Schema, body), self.schemas)
        elif opcode == Opcode.CHANNEL:
            self.channel(_parse(Channel, body), self.channels)
        elif opcode == Opcode.MESSAGE:
            self.message(body)
        elif opcode == Opcode.ATTACHMENT:
            self.attachment(offset, body)
        elif opcode == Opcode.METADATA:
            self.metadata[offset] = (_parse(Metadata, body).name, _PREFIX + len(body))

    def schema(self, schema: Schema, into: dict[int, Schema]) -> None:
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
        if channel.schema_id != 0 and channel.schema_id not in self.schemas:
            self.problem(f"channel {channel.id} ({channel.topic}) uses schema {channel.schema_id} "
                         "before it is defined")
        known = into.get(channel.id)
        if known is not None and known != channel:
            self.problem(f"channel id {channel.id} redefined with different content")
        into[channel.id] = channel

    def message(self, body: bytes) -> tuple[int, int]:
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
        (name_length,) = struct.unpack_from("<I", body, 16)  # after log_time, create_time
        name = body[20:20 + name_length].decode("utf-8", "replace")
        (stored,) = struct.unpack_from("<I", body, len(body) - 4)
        if stored == 0:
            self.problem(f"attachment {name!r} has no CRC")
        elif zlib.crc32(body[:-4]) != stored:
            self.problem(f"attachment {name!r} at offset {offset} fails its CRC")
        self.attachments[offset] = (name, _PREFIX + len(body))

    def chunk(self, offset: int, body: bytes) -> _Chunk:
        record = _parse(Chunk, body)
        info = self.chunks[offset] = _Chunk(offset, _PREFIX + len(body), record, {})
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
                    self.problem(f"{where}: {_name(opcode)} record is not allowed in a chunk")
            except Exception as exc:
                self.problem(f"{where}: malformed {_name(opcode)} record at {inner}: "
                             f"{describe_error(exc)}")
        span = (record.message_start_time, record.message_end_time)
        if times and (min(times), max(times)) != span:
            self.problem(f"{where}: message times [{min(times)}, {max(times)}] differ from the "
                         f"chunk's {list(span)}")
        return info

    def message_index(self, offset: int, body: bytes, chunk: _Chunk | None) -> None:
        index = _parse(MessageIndex, body)
        if chunk is None:
            self.problem(f"MessageIndex at offset {offset} does not follow a chunk")
            return
        chunk.index_offsets[index.channel_id] = offset
        listed = sorted(chunk.entries.get(index.channel_id, []))
        if not chunk.damaged and sorted(index.records) != listed:
            self.problem(f"chunk at offset {chunk.offset}: MessageIndex of channel "
                         f"{index.channel_id} does not match the messages in the chunk")

    def finish_chunk(self, chunk: _Chunk) -> None:
        if not chunk.index_offsets or chunk.damaged:
            return  # a file written without message indexes, or a chunk already reported
        for channel_id in sorted(chunk.entries.keys() - chunk.index_offsets.keys()):
            self.problem(f"chunk at offset {chunk.offset}: no MessageIndex for channel "
                         f"{channel_id}")

    def data_end(self, offset: int, record: DataEnd) -> None:
        if record.data_section_crc == 0:
            self.problem("data section has no CRC (DataEnd.data_section_crc = 0)")
        elif zlib.crc32(self.buf[:offset]) != record.data_section_crc:
            self.problem("data section fails its CRC (file corrupted)")

    # -- summary section --------------------------------------------------------------------

    def summary_record(self, opcode: int, body: bytes) -> None:
        if opcode == Opcode.SCHEMA:
            self.schema(_parse(Schema, body), self.summary_schemas)
        elif opcode == Opcode.CHANNEL:
            self.channel(_parse(Channel, body), self.summary_channels)
        else:
            self.summary[opcode].append(_parse(_SUMMARY_PARSERS[opcode], body))

    def footer(self, offset: int, footer: Footer, data_end_at: int | None) -> None:
        if footer.summary_start == 0:
            self.problem("no summary section (Footer.summary_start = 0)")
            return
        if data_end_at is not None and footer.summary_start != data_end_at + _PREFIX + 4:
            self.problem(f"Footer.summary_start is {footer.summary_start}, the summary starts at "
                         f"{data_end_at + _PREFIX + 4}")
        # The CRC covers the summary and the footer up to its summary_offset_start field.
        covered = self.buf[footer.summary_start:offset + _PREFIX + 16]
        if footer.summary_crc == 0:
            self.problem("summary section has no CRC (Footer.summary_crc = 0)")
        elif zlib.crc32(covered) != footer.summary_crc:
            self.problem("summary section fails its CRC (file corrupted)")

    def check_content(self) -> None:
        for channel_id, (count, first) in sorted(self.bad_json.items()):
            self.problem(f"{self.topic(channel_id)}: {count} message(s) are not valid JSON "
                         f"(first at {first})")
        for channel_id, count in sorted(self.decreasing.items()):
            self.problem(f"{self.topic(channel_id)}: log time decreases {count} time(s)")
        if not self.metadata:
            self.problem("no Metadata record")
        if not self.attachments:
            self.problem("no Attachment record")

    def check_summary(self) -> None:
        statistics = self.summary[Opcode.STATISTICS]
        if len(statistics) != 1:
            self.problem(f"{len(statistics)} Statistics records in the summary (expected 1)")
        if statistics:
            self.check_statistics(statistics[0])
        for kind, summary, data in (("schema", self.summary_schemas, self.schemas),
                                    ("channel", self.summary_channels, self.channels)):
            for record_id, record in summary.items():
                if data.get(record_id) not in (None, record):
                    self.problem(f"summary {kind} {record_id} differs from the data section's")
            if summary and data.keys() - summary.keys():
                self.problem(f"{kind}(s) {sorted(data.keys() - summary.keys())} missing from "
                             "the summary")
        self.check_chunk_indexes()
        for kind, opcode, records in (("attachment", Opcode.ATTACHMENT_INDEX, self.attachments),
                                      ("metadata", Opcode.METADATA_INDEX, self.metadata)):
            indexes = self.summary[opcode]
            if len(indexes) != len(records):
                self.problem(f"{len(indexes)} {kind} index records for {len(records)} {kind} "
                             "records")
            for index in indexes:
                if records.get(index.offset) != (index.name, index.length):
                    self.problem(f"{kind} index {index.name!r} does not point at its record")
        for group in self.summary[Opcode.SUMMARY_OFFSET]:
            # The Python writer also points at empty groups (group_length 0): nothing to check.
            if group.group_length and self.record_at.get(group.group_start) != group.group_opcode:
                self.problem(f"SummaryOffset for {_name(group.group_opcode)} points at offset "
                             f"{group.group_start}, which holds no such record")

    def check_statistics(self, stats: Statistics) -> None:
        # Messages in damaged chunks were not counted: comparing counts would only repeat that.
        damaged = any(chunk.damaged for chunk in self.chunks.values())
        expected = {"schema_count": len(self.schemas), "channel_count": len(self.channels),
                    "attachment_count": len(self.attachments),
                    "metadata_count": len(self.metadata), "chunk_count": len(self.chunks)}
        if not damaged:
            expected["message_count"] = sum(self.counts.values())
            if self.times:
                expected["message_start_time"], expected["message_end_time"] = self.times
        for name, value in expected.items():
            if getattr(stats, name) != value:
                self.problem(f"Statistics.{name} is {getattr(stats, name)}, the file holds {value}")
        if damaged:
            return
        for channel_id in sorted(set(stats.channel_message_counts) | set(self.counts)):
            said = stats.channel_message_counts.get(channel_id, 0)
            found = self.counts.get(channel_id, 0)
            if said != found:
                self.problem(f"{self.topic(channel_id)}: Statistics counts {said} messages, the "
                             f"file holds {found}")

    def check_chunk_indexes(self) -> None:
        indexes = self.summary[Opcode.CHUNK_INDEX]
        if len(indexes) != len(self.chunks):
            self.problem(f"{len(indexes)} ChunkIndex records for {len(self.chunks)} chunks")
        for index in indexes:
            chunk = self.chunks.get(index.chunk_start_offset)
            where = f"ChunkIndex for offset {index.chunk_start_offset}"
            if chunk is None:
                self.problem(f"{where}: no chunk there")
                continue
            record = chunk.record
            fields = {"message_start_time": record.message_start_time,
                      "message_end_time": record.message_end_time, "chunk_length": chunk.length,
                      "compression": record.compression, "compressed_size": len(record.data),
                      "uncompressed_size": record.uncompressed_size,
                      "message_index_length": chunk.index_length}
            for name, value in fields.items():
                if getattr(index, name) != value:
                    self.problem(f"{where}: {name} is {getattr(index, name)}, the chunk has "
                                 f"{value}")
            if index.message_index_offsets != chunk.index_offsets:
                self.problem(f"{where}: message index offsets differ from the MessageIndex "
                             "records")

    def topic(self, channel_id: int) -> str:
        channel = self.channels.get(channel_id)
        return f"channel {channel_id} ({channel.topic})" if channel else f"channel {channel_id}"


def _run(path, expect_topics: Iterable[str] | None) -> _Checker:
    try:
        buf = Path(path).read_bytes()
    except OSError as exc:
        checker = _Checker(b"")
        checker.problem(f"cannot read file: {exc.strerror or exc}")
        return checker
    checker = _Checker(buf)
    if not buf:
        checker.problem("file is empty")
        return checker
    checker.run()
    per_topic: Counter[str] = Counter()
    for channel_id, channel in checker.channels.items():
        per_topic[channel.topic] += checker.counts.get(channel_id, 0)
    for topic in expect_topics or ():
        if topic not in per_topic:
            checker.problem(f"expected topic {topic} has no channel")
        elif per_topic[topic] == 0:
            checker.problem(f"expected topic {topic} has no messages")
    if len(checker.problems) > MAX_PROBLEMS:
        extra = len(checker.problems) - MAX_PROBLEMS
        checker.problems[MAX_PROBLEMS:] = [f"... and {extra} more problem(s)"]
    return checker


def check_mcap(path, expect_topics: Iterable[str] | None = None) -> list[str]:
    """Check one MCAP file the way ``mcap doctor`` does, plus gpcbench's own rules.

    Parameters
    ----------
    path : str or Path
        File to check.
    expect_topics : iterable of str, optional
        Topics that must have a channel with at least one message.

    Returns
    -------
    list of str
        One line per problem (at most :data:`MAX_PROBLEMS`, then a count); empty when the
        file is fine.
    """
    return _run(path, expect_topics).problems


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit code (0: every file OK, 1: problems)."""
    parser = argparse.ArgumentParser(
        prog="python -m gpcbench.tools.check_mcap",
        description="Check MCAP files: structure, CRCs, JSON messages, statistics.")
    parser.add_argument("files", nargs="+", metavar="FILE", help="MCAP file(s) to check")
    parser.add_argument("--expect-topics", default="", metavar="TOPICS",
                        help="comma-separated topics that must have messages, e.g. /state,/tf")
    args = parser.parse_args(argv)
    expect = [t.strip() for t in args.expect_topics.split(",") if t.strip()]
    failed = 0
    for path in args.files:
        checker = _run(path, expect)
        failed += bool(checker.problems)
        for line in checker.problems:
            print(f"{path}: {line}")
        if not checker.problems:
            print(f"{path}: OK ({sum(checker.counts.values())} messages on "
                  f"{len(checker.channels)} channels, {len(checker.chunks)} chunks)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
