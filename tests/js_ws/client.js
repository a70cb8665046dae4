#!/usr/bin/env node
// An independent Foxglove WebSocket client for the bridge's tests.
//
// It uses only Foxglove's own npm packages: @foxglove/ws-protocol speaks the protocol,
// @foxglove/rosmsg parses the ros2msg schema the server advertises, and
// @foxglove/rosmsg2-serialization decodes the CDR payloads with it. Nothing of mts is used.
//
// usage: node client.js --url ws://127.0.0.1:8765 --topics /a,/b [--count 5] [--timeout 15]
//
// Prints one JSON object per line on stdout:
//   {"event":"open","protocol":<the negotiated subprotocol>}
//   {"event":"advertise","channel":{id,topic,encoding,schemaName,schemaEncoding,schema}}
//   {"event":"subscribed","topic":...}
//   {"event":"resubscribed","topic":...,"reason":"..."}   (see onUnknownChannel below)
//   {"event":"message","topic":...,"logTime":"<ns>","message":{...decoded...}}
//   {"event":"done"}
// and exits 0 once --count messages of every requested topic were decoded; exits 1 (reason
// on stderr) on a timeout, a connection error, or a channel it cannot decode.
"use strict";

const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { parse } = require("@foxglove/rosmsg");
const { MessageReader } = require("@foxglove/rosmsg2-serialization");
const WebSocket = require("ws");

function parseArgs(argv) {
  const args = { url: "", topics: [], count: 5, timeout: 15 };
  for (let i = 0; i < argv.length; i += 2) {
    const [key, value] = [argv[i], argv[i + 1]];
    if (value === undefined) throw new Error(`${key} needs a value`);
    if (key === "--url") args.url = value;
    else if (key === "--topics") args.topics = value.split(",").filter((t) => t.length > 0);
    else if (key === "--count") args.count = Number(value);
    else if (key === "--timeout") args.timeout = Number(value);
    else throw new Error(`unknown option ${key}`);
  }
  if (!args.url || args.topics.length === 0) throw new Error("--url and --topics are required");
  if (!(args.count >= 1)) throw new Error("--count must be >= 1");
  if (!(args.timeout > 0)) throw new Error("--timeout must be > 0 s");
  return args;
}

// JSON for decoded ROS values: 64-bit integers arrive as BigInt, arrays of numbers as typed
// arrays. BigInts within the exact-double range become numbers, others decimal strings.
function replacer(_key, value) {
  if (typeof value === "bigint") {
    const n = Number(value);
    return Number.isSafeInteger(n) ? n : value.toString();
  }
  if (ArrayBuffer.isView(value)) return Array.from(value);
  return value;
}

function emit(obj) {
  process.stdout.write(JSON.stringify(obj, replacer) + "\n");
}

function fail(reason) {
  process.stderr.write(`js_ws client: ${reason}\n`);
  process.exit(1);
}

function main() {
  let args;
  try {
    args = parseArgs(process.argv.slice(2));
  } catch (e) {
    fail(e.message);
  }
  const wanted = new Set(args.topics);
  const received = new Map(args.topics.map((t) => [t, 0]));
  const bySubscription = new Map(); // subscription id -> {topic, reader}
  const byChannel = new Map(); // channel id -> {topic, reader}, for channels we subscribed to
  const subscribedTopics = new Set();

  const timer = setTimeout(() => {
    const missing = [...received].filter(([, n]) => n < args.count).map(([t, n]) => `${t} (${n})`);
    fail(`timed out after ${args.timeout} s; too few messages on: ${missing.join(", ")}`);
  }, args.timeout * 1000);

  // foxglove-sdk servers (0.x, and ros foxglove_bridge >= 3) name the protocol
  // "foxglove.sdk.v1"; it is the same protocol as the older "foxglove.websocket.v1", which
  // @foxglove/ws-protocol names. Offer both; the server picks one.
  const ws = new WebSocket(args.url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  const client = new FoxgloveClient({ ws });
  let done = false;
  client.on("open", () => emit({ event: "open", protocol: ws.protocol }));
  client.on("close", (event) => {
    if (!done) fail(`the server closed the connection (code ${event && event.code}) before enough messages came`);
  });
  client.on("error", (err) => fail(`connection error: ${err && err.message ? err.message : err}`));
  client.on("advertise", (channels) => {
    for (const ch of channels) {
      emit({ event: "advertise", channel: ch });
      if (!wanted.has(ch.topic) || subscribedTopics.has(ch.topic)) continue;
      if (ch.encoding !== "cdr" || ch.schemaEncoding !== "ros2msg") {
        fail(`${ch.topic}: encoding ${ch.encoding}/${ch.schemaEncoding}, expected cdr/ros2msg`);
      }
      let reader;
      try {
        reader = new MessageReader(parse(ch.schema, { ros2: true }));
      } catch (e) {
        fail(`${ch.topic}: cannot parse the ros2msg schema of ${ch.schemaName}: ${e.message}`);
      }
      const subscriptionId = client.subscribe(ch.id);
      bySubscription.set(subscriptionId, { topic: ch.topic, reader });
      byChannel.set(ch.id, { topic: ch.topic, reader, subscriptionId });
      subscribedTopics.add(ch.topic);
      emit({ event: "subscribed", topic: ch.topic });
    }
  });
  client.on("unadvertise", (ids) => {
    for (const id of ids) byChannel.delete(id);
  });
  // foxglove-sdk (through 0.30.3) sends a channel's advertisement before it records the
  // channel as advertised to that client; a subscribe that comes back inside that window is
  // refused with the status "Unknown channel ID: N" and nothing is ever sent on it. The
  // channel is real (we hold its advertisement), so subscribe again, as a careful client does.
  client.on("status", (s) => {
    const m = /Unknown channel ID: (\d+)/.exec(s.message || "");
    const entry = m && byChannel.get(Number(m[1]));
    if (!entry) return;
    bySubscription.delete(entry.subscriptionId);
    setTimeout(() => {
      if (byChannel.get(Number(m[1])) !== entry) return; // unadvertised meanwhile
      entry.subscriptionId = client.subscribe(Number(m[1]));
      bySubscription.set(entry.subscriptionId, { topic: entry.topic, reader: entry.reader });
      emit({ event: "resubscribed", topic: entry.topic, reason: s.message });
    }, 50);
  });
  client.on("message", ({ subscriptionId, timestamp, data }) => {
    const sub = bySubscription.get(subscriptionId);
    if (sub === undefined) return;
    const n = received.get(sub.topic);
    if (n >= args.count) return;
    let message;
    try {
      message = sub.reader.readMessage(data);
    } catch (e) {
      fail(`${sub.topic}: cannot decode a message: ${e.message}`);
    }
    emit({ event: "message", topic: sub.topic, logTime: timestamp.toString(), message });
    received.set(sub.topic, n + 1);
    if ([...received.values()].every((k) => k >= args.count)) {
      clearTimeout(timer);
      done = true;
      emit({ event: "done" });
      client.close();
    }
  });
}

main();
