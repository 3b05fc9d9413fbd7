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
import sys
import zlib
from collections import Counter
from collections.abc import Iterable

from mcap.opcode import Opcode
from mcap.records import Channel, DataEnd, Footer, Schema, Statistics

from gpcbench._files import MAX_MCAP_BYTES, read_bounded
from gpcbench.log.reader import MCAP_MAGIC, describe_error
from gpcbench.tools.mcap_data import (
    DATA_RECORDS,
    PREFIX,
    SUMMARY_PARSERS,
    SUMMARY_RECORDS,
    ChunkInfo,
    DataSection,
    opcode_name,
    parse_record,
)

__all__ = ["MAX_PROBLEMS", "check_mcap", "main"]

#: At most this many problems are listed per file; the rest are counted.
MAX_PROBLEMS = 50


class _Checker(DataSection):
    """The walk over the whole file, and the summary-section checks."""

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
        chunk: ChunkInfo | None = None  # the chunk whose MessageIndex records may follow
        for offset, opcode, body in self.records(buf, pos, "file"):
            pos = offset + PREFIX + len(body)
            if offset == len(MCAP_MAGIC):
                if opcode != Opcode.HEADER:
                    self.problem(f"first record is {opcode_name(opcode)}, not HEADER")
                continue
            if chunk is not None and opcode != Opcode.MESSAGE_INDEX:
                chunk.index_length = offset - (chunk.offset + chunk.length)
                self.finish_chunk(chunk)
                chunk = None
            try:
                if opcode == Opcode.FOOTER:
                    footer_at = offset
                    self.footer(offset, parse_record(Footer, body), data_end_at)
                    break
                if in_summary:
                    if opcode in SUMMARY_RECORDS:
                        self.record_at[offset] = opcode
                        self.summary_record(opcode, body)
                    else:
                        self.problem(f"{opcode_name(opcode)} record at offset {offset} in the summary")
                elif opcode == Opcode.DATA_END:
                    data_end_at, in_summary = offset, True
                    self.data_end(offset, parse_record(DataEnd, body))
                elif opcode not in DATA_RECORDS:
                    self.problem(f"{opcode_name(opcode)} record at offset {offset} in the data section")
                elif opcode == Opcode.CHUNK:
                    chunk = self.chunk(offset, body)
                elif opcode == Opcode.MESSAGE_INDEX:
                    self.message_index(offset, body, chunk)
                else:
                    self.data_record(offset, opcode, body)
            except Exception as exc:  # a damaged record body: report it and go on
                self.problem(f"malformed {opcode_name(opcode)} record at offset {offset}: "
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

    # -- summary section --------------------------------------------------------------------

    def summary_record(self, opcode: int, body: bytes) -> None:
        if opcode == Opcode.SCHEMA:
            self.schema(parse_record(Schema, body), self.summary_schemas)
        elif opcode == Opcode.CHANNEL:
            self.channel(parse_record(Channel, body), self.summary_channels)
        else:
            self.summary[opcode].append(parse_record(SUMMARY_PARSERS[opcode], body))

    def footer(self, offset: int, footer: Footer, data_end_at: int | None) -> None:
        if footer.summary_start == 0:
            self.problem("no summary section (Footer.summary_start = 0)")
            return
        if data_end_at is not None and footer.summary_start != data_end_at + PREFIX + 4:
            self.problem(f"Footer.summary_start is {footer.summary_start}, the summary starts at "
                         f"{data_end_at + PREFIX + 4}")
        # The CRC covers the summary and the footer up to its summary_offset_start field.
        covered = self.buf[footer.summary_start:offset + PREFIX + 16]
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
                self.problem(f"SummaryOffset for {opcode_name(group.group_opcode)} points at offset "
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




def _run(path, expect_topics: Iterable[str] | None) -> _Checker:
    try:
        buf = read_bounded(path, MAX_MCAP_BYTES, "MCAP")
    except ValueError as exc:
        checker = _Checker(b"")
        checker.problem(f"cannot read file: {exc}")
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
