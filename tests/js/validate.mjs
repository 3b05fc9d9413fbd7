#!/usr/bin/env node
// Independent reader for gpcbench run.mcap files: the TypeScript @mcap stack that
// Foxglove-style tools use, so a file that passes here is not only "readable by Python".
//
//   node tests/js/validate.mjs FILE [--json]
//
// 1. stream pass: McapStreamReader with validateCrcs over the whole file (chunk CRCs,
//    truncation), plus the DataEnd data-section CRC, which the stream reader leaves unchecked;
// 2. indexed pass: McapIndexedReader over a FileHandleReadable (summary CRC, chunk indexes),
//    reading every message, metadata record and attachment;
// 3. JSON.parse of every `json` message (rejects NaN/Infinity tokens);
// 4. per-channel message counts equal the Statistics record, and equal between both passes.
//
// Prints a summary (JSON with --json: {ok, file, messages, channels: {topic: count},
// metadata, attachments, errors: [...]}) and exits 0 when the file is fine, 1 otherwise
// (2 on bad usage). Needs Node >= 20.15 (zlib.crc32) and `npm install` in this folder.

import { open, readFile } from "node:fs/promises";
import { crc32 } from "node:zlib";

import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers } from "@mcap/support";

const DATA_END_RECORD_SIZE = 1 + 8 + 4; // opcode, length, data_section_crc
const FOOTER_RECORD_SIZE = 1 + 8 + 8 + 8 + 4; // opcode, length, summary_start, summary_offset_start, crc
const MAGIC_SIZE = 8;
const MAX_ERRORS = 50;
const utf8 = new TextDecoder("utf-8", { fatal: true });

function countsByTopic(countsById, channelsById) {
  const out = {};
  for (const [id, count] of countsById) {
    const topic = channelsById.get(id)?.topic ?? `<channel ${id}>`;
    out[topic] = (out[topic] ?? 0) + Number(count);
  }
  return out;
}

function sameCounts(a, b) {
  const keys = new Set([...a.keys(), ...b.keys()]);
  for (const key of keys) {
    if (Number(a.get(key) ?? 0) !== Number(b.get(key) ?? 0)) {
      return false;
    }
  }
  return true;
}

async function streamPass(buffer, decompressHandlers, errors) {
  const channels = new Map();
  const counts = new Map();
  const badJson = new Map(); // channel id -> [count, first error]
  let statistics;
  let footer;
  let dataEnd;
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  reader.append(buffer);
  try {
    for (let record; (record = reader.nextRecord()); ) {
      switch (record.type) {
        case "Channel":
          channels.set(record.id, record);
          break;
        case "Message": {
          counts.set(record.channelId, (counts.get(record.channelId) ?? 0) + 1);
          const channel = channels.get(record.channelId);
          if (channel === undefined) {
            errors.push(`stream: message on channel ${record.channelId} before its Channel record`);
          } else if (channel.messageEncoding === "json") {
            try {
              JSON.parse(utf8.decode(record.data));
            } catch (err) {
              const [n, first] = badJson.get(record.channelId) ?? [0, `log time ${record.logTime}: ${err.message}`];
              badJson.set(record.channelId, [n + 1, first]);
            }
          }
          break;
        }
        case "Statistics":
          statistics = record;
          break;
        case "DataEnd":
          dataEnd = record;
          break;
        case "Footer":
          footer = record;
          break;
        default:
          break;
      }
    }
    if (!reader.done()) {
      errors.push(`stream: file ends before the footer (${reader.bytesRemaining()} bytes left unparsed; truncated?)`);
    }
  } catch (err) {
    errors.push(`stream: ${err.message}`);
  }
  for (const [id, [n, first]] of badJson) {
    errors.push(`json: ${n} message(s) on ${channels.get(id)?.topic} are not valid JSON (first at ${first})`);
  }
  if (footer !== undefined && dataEnd !== undefined) {
    // DataEnd sits right before the summary (or right before the footer if there is none).
    const dataEndOffset =
      footer.summaryStart !== 0n
        ? Number(footer.summaryStart) - DATA_END_RECORD_SIZE
        : buffer.byteLength - MAGIC_SIZE - FOOTER_RECORD_SIZE - DATA_END_RECORD_SIZE;
    if (dataEnd.dataSectionCrc === 0) {
      errors.push("stream: data section has no CRC");
    } else if (crc32(buffer.subarray(0, dataEndOffset)) !== dataEnd.dataSectionCrc) {
      errors.push("stream: data section fails its CRC");
    }
  } else if (footer !== undefined) {
    errors.push("stream: no DataEnd record");
  }
  return { channels, counts, statistics };
}

async function indexedPass(path, decompressHandlers, errors) {
  const handle = await open(path, "r");
  try {
    const reader = await McapIndexedReader.Initialize({
      readable: new FileHandleReadable(handle),
      decompressHandlers,
    });
    const counts = new Map();
    for await (const message of reader.readMessages({ validateCrcs: true })) {
      counts.set(message.channelId, (counts.get(message.channelId) ?? 0) + 1);
    }
    let metadata = 0;
    for await (const _ of reader.readMetadata()) {
      metadata += 1;
    }
    let attachments = 0;
    for await (const _ of reader.readAttachments({ validateCrcs: true })) {
      attachments += 1;
    }
    return { reader, counts, metadata, attachments };
  } catch (err) {
    errors.push(`indexed: ${err.message}`);
    return undefined;
  } finally {
    await handle.close();
  }
}

export async function validate(path) {
  const errors = [];
  let buffer;
  try {
    buffer = await readFile(path);
  } catch (err) {
    return { ok: false, file: path, messages: 0, channels: {}, metadata: 0, attachments: 0, errors: [err.message] };
  }
  const decompressHandlers = await loadDecompressHandlers();
  const stream = await streamPass(buffer, decompressHandlers, errors);
  const indexed = await indexedPass(path, decompressHandlers, errors);

  const statistics = indexed?.reader.statistics ?? stream.statistics;
  if (statistics === undefined) {
    errors.push("no Statistics record");
  } else {
    const statsCounts = statistics.channelMessageCounts;
    if (!sameCounts(statsCounts, stream.counts)) {
      errors.push(
        `stream pass counts ${JSON.stringify(countsByTopic(stream.counts, stream.channels))} differ from Statistics ${JSON.stringify(countsByTopic(statsCounts, stream.channels))}`,
      );
    }
    if (indexed !== undefined && !sameCounts(statsCounts, indexed.counts)) {
      errors.push(
        `indexed pass counts ${JSON.stringify(countsByTopic(indexed.counts, stream.channels))} differ from Statistics ${JSON.stringify(countsByTopic(statsCounts, stream.channels))}`,
      );
    }
    const total = [...stream.counts.values()].reduce((a, b) => a + b, 0);
    if (Number(statistics.messageCount) !== total) {
      errors.push(`Statistics.messageCount is ${statistics.messageCount}, the stream pass read ${total}`);
    }
  }
  if (indexed !== undefined && !sameCounts(stream.counts, indexed.counts)) {
    errors.push("stream and indexed passes read different message counts");
  }
  if (indexed !== undefined && indexed.metadata === 0) {
    errors.push("no metadata record");
  }
  if (indexed !== undefined && indexed.attachments === 0) {
    errors.push("no attachment");
  }
  const messages = [...stream.counts.values()].reduce((a, b) => a + b, 0);
  return {
    ok: errors.length === 0,
    file: path,
    messages,
    channels: countsByTopic(stream.counts, stream.channels),
    metadata: indexed?.metadata ?? 0,
    attachments: indexed?.attachments ?? 0,
    errors: errors.length > MAX_ERRORS ? [...errors.slice(0, MAX_ERRORS), `... and ${errors.length - MAX_ERRORS} more`] : errors,
  };
}

async function main(argv) {
  const args = argv.filter((a) => a !== "--json");
  const asJson = args.length !== argv.length;
  if (args.length !== 1 || args[0].startsWith("-")) {
    process.stderr.write("usage: node validate.mjs FILE [--json]\n");
    return 2;
  }
  const result = await validate(args[0]);
  if (asJson) {
    process.stdout.write(`${JSON.stringify(result)}\n`);
  } else if (result.ok) {
    process.stdout.write(
      `${result.file}: OK (${result.messages} messages on ${Object.keys(result.channels).length} channels)\n`,
    );
  } else {
    for (const error of result.errors) {
      process.stdout.write(`${result.file}: ${error}\n`);
    }
  }
  return result.ok ? 0 : 1;
}

process.exitCode = await main(process.argv.slice(2));
