#!/usr/bin/env node
// Independent live client for gpcbench's Foxglove WebSocket server: the official
// @foxglove/ws-protocol client over `ws`, as a viewer would connect.
//
//   node tests/js/live_client.mjs ws://127.0.0.1:8765 [--expect N] [--timeout S] [--dump TOPIC]
//
// Subscribes to every advertised channel, decodes each JSON message (rejecting NaN/Infinity
// tokens), checks that log times never go backwards on a channel, and stops after N messages
// in all, or when the server closes, or after the timeout. Prints one JSON summary:
// {ok, messages, channels: {topic: count}, schemas: {topic: schemaName}, encodings: {...},
//  first_time_ns: {topic: t}, last_time_ns: {topic: t}, errors: [...]}, plus with --dump
// `dump: [[log_time_ns, message], ...]` for that topic; exits 0 when ok.

import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const args = process.argv.slice(2);
if (args.length < 1) {
  console.error("usage: live_client.mjs URL [--expect N] [--timeout S]");
  process.exit(2);
}
const url = args[0];
const option = (name, fallback) => {
  const i = args.indexOf(name);
  return i >= 0 ? Number(args[i + 1]) : fallback;
};
const expect = option("--expect", Infinity);
const timeoutS = option("--timeout", 30);
const dumpIndex = args.indexOf("--dump");
const dumpTopic = dumpIndex >= 0 ? args[dumpIndex + 1] : null;

const utf8 = new TextDecoder("utf-8", { fatal: true });
const summary = { ok: false, messages: 0, channels: {}, schemas: {}, encodings: {}, first_time_ns: {},
  last_time_ns: {}, errors: [] };
if (dumpTopic !== null) summary.dump = [];
const topics = new Map(); // channel id -> topic
const subscriptions = new Map(); // subscription id -> channel id
let finished = false;

function finish(code) {
  if (finished) return;
  finished = true;
  summary.ok = summary.errors.length === 0 && summary.messages > 0;
  try { client.close(); } catch { /* already closed */ }
  // A pipe is written asynchronously: exit only once the whole summary is out.
  process.stdout.write(JSON.stringify(summary) + "\n", () => process.exit(code ?? (summary.ok ? 0 : 1)));
}

// The Foxglove SDK server speaks the ws-protocol spec under the subprotocol name "foxglove.sdk.v1";
// older servers use "foxglove.websocket.v1" (the client library's default). Offer both.
const ws = new WebSocket(url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
client.on("error", (err) => { summary.errors.push(`error: ${err?.message ?? err}`); finish(1); });
client.on("close", () => finish());
client.on("advertise", (channels) => {
  for (const ch of channels) {
    topics.set(ch.id, ch.topic);
    summary.schemas[ch.topic] = ch.schemaName;
    summary.encodings[ch.topic] = ch.encoding;
    summary.channels[ch.topic] = 0;
    subscriptions.set(client.subscribe(ch.id), ch.id);
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const topic = topics.get(subscriptions.get(subscriptionId)) ?? `<subscription ${subscriptionId}>`;
  const t = BigInt(timestamp);
  try {
    const decoded = JSON.parse(utf8.decode(data));
    if (topic === dumpTopic) summary.dump.push([t.toString(), decoded]);
  } catch (err) {
    summary.errors.push(`${topic}: not JSON: ${err.message}`);
  }
  if (summary.last_time_ns[topic] !== undefined && t < BigInt(summary.last_time_ns[topic])) {
    summary.errors.push(`${topic}: log time went backwards (${t} after ${summary.last_time_ns[topic]})`);
  }
  if (summary.first_time_ns[topic] === undefined) summary.first_time_ns[topic] = t.toString();
  summary.last_time_ns[topic] = t.toString();
  summary.channels[topic] = (summary.channels[topic] ?? 0) + 1;
  summary.messages += 1;
  if (summary.messages >= expect) finish();
});
setTimeout(() => { summary.errors.push(`timeout after ${timeoutS} s`); finish(1); }, timeoutS * 1000);
