#!/usr/bin/env node
// A Foxglove WebSocket client that acts on the rig as the Foxglove app's Service Call and
// Publish panels do, and reads the server's time (only @foxglove/ws-protocol and Foxglove's
// ROS 2 CDR serialization; nothing of mts).
//
// usage: node act.js --url ws://127.0.0.1:8765 [--call NAME=JSON]... [--encoding cdr]
//                    [--publish TOPIC=JSON --type pkg/msg/Type --schema-file FILE --count N]
//                    [--advertise TOPIC=pkg/msg/Type] [--time N] [--timeout 20]
//   --call      waits until the service is advertised, encodes the request with the request
//               schema the server advertised, calls it and decodes the response; in order
//   --encoding  the request encoding to send (default: the one the server advertised)
//   --publish   advertises a client channel on TOPIC (cdr, TYPE) and publishes the message N
//               times, 20 ms apart, 3 s after advertising it, after the calls; the
//               definition comes from FILE
//   --advertise advertises a client channel that the server is expected to refuse (status)
//   --time      waits for N time messages
//
// Prints one JSON object per line:
//   {"event":"serverInfo","capabilities":[...],"supportedEncodings":[...]}
//   {"event":"response","service":NAME,"type":T,"data":{...}}
//   {"event":"failure","service":NAME,"message":"..."}
//   {"event":"published","topic":TOPIC,"count":N}
//   {"event":"time","timestamp":"ns"}
//   {"event":"status","level":N,"message":"..."}
// and exits 0 once every request is done; 1 on a timeout or a connection error.
"use strict";

const fs = require("fs");
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { parse } = require("@foxglove/rosmsg");
const { MessageReader, MessageWriter } = require("@foxglove/rosmsg2-serialization");
const WebSocket = require("ws");

function parseArgs(argv) {
  const args = { url: "", calls: [], encoding: null, publish: null, type: null, schemaFile: null,
    count: 10, advertise: [], time: 0, timeout: 20 };
  const split = (value, what) => {
    const cut = value.indexOf("=");
    if (cut < 0) throw new Error(`${what} takes NAME=VALUE`);
    return [value.slice(0, cut), value.slice(cut + 1)];
  };
  for (let i = 0; i < argv.length; i += 2) {
    const [key, value] = [argv[i], argv[i + 1]];
    if (value === undefined) throw new Error(`${key} needs a value`);
    if (key === "--url") args.url = value;
    else if (key === "--call") {
      const [name, json] = split(value, "--call");
      args.calls.push({ name, request: JSON.parse(json) });
    } else if (key === "--encoding") args.encoding = value;
    else if (key === "--publish") {
      const [topic, json] = split(value, "--publish");
      args.publish = { topic, message: JSON.parse(json) };
    } else if (key === "--type") args.type = value;
    else if (key === "--schema-file") args.schemaFile = value;
    else if (key === "--count") args.count = Number(value);
    else if (key === "--advertise") {
      const [topic, type] = split(value, "--advertise");
      args.advertise.push({ topic, type });
    } else if (key === "--time") args.time = Number(value);
    else if (key === "--timeout") args.timeout = Number(value);
    else throw new Error(`unknown option ${key}`);
  }
  if (!args.url) throw new Error("--url is required");
  if (args.publish && (!args.type || !args.schemaFile)) throw new Error("--publish needs --type and --schema-file");
  return args;
}

const plain = (v) => {
  if (typeof v === "bigint") return v.toString();
  if (ArrayBuffer.isView(v)) return Array.from(v, plain);
  if (Array.isArray(v)) return v.map(plain);
  if (v && typeof v === "object") return Object.fromEntries(Object.entries(v).map(([k, x]) => [k, plain(x)]));
  return v;
};

function main() {
  const args = parseArgs(process.argv.slice(2));
  const print = (o) => process.stdout.write(JSON.stringify(o) + "\n");
  const timer = setTimeout(() => {
    process.stderr.write(`timed out after ${args.timeout} s\n`);
    process.exit(1);
  }, args.timeout * 1000);
  const finish = () => {
    clearTimeout(timer);
    client.close();
    process.exit(0);
  };
  const client = new FoxgloveClient({
    ws: new WebSocket(args.url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]),
  });
  const services = new Map(); // name -> service
  const pending = new Map(); // callId -> {name, service}
  let nextCall = 0;
  let callsDone = 0;
  let timesSeen = 0;
  let published = args.publish === null;
  let started = false;

  const done = () => callsDone === args.calls.length && published && timesSeen >= args.time;

  let publishing = false;
  const publish = () => {
    if (publishing) return;
    publishing = true;
    const text = fs.readFileSync(args.schemaFile, "utf8");
    const writer = new MessageWriter(parse(text, { ros2: true }));
    const id = client.advertise({ topic: args.publish.topic, encoding: "cdr", schemaName: args.type,
      schema: text, schemaEncoding: "ros2msg" });
    // the app advertises when the panel opens, well before the first click: give the bridge's
    // new ROS publisher three seconds to be matched by the topic's subscribers before publishing
    let n = 0;
    setTimeout(() => startTicks(), 3000);
    const startTicks = () => { const tick = setInterval(() => {
      client.sendMessage(id, writer.writeMessage(args.publish.message));
      n += 1;
      if (n >= args.count) {
        clearInterval(tick);
        print({ event: "published", topic: args.publish.topic, count: n });
        published = true;
        setTimeout(() => { if (done()) finish(); }, 300); // let the last frames leave
      }
    }, 20); };
  };

  const callNext = () => {
    if (nextCall >= args.calls.length) {
      if (args.publish !== null) publish();
      else if (done()) finish();
      return;
    }
    if (pending.size > 0) return; // one call at a time, in order
    const { name, request } = args.calls[nextCall];
    const service = services.get(name);
    if (service === undefined) return; // called again when it is advertised
    const def = service.request;
    const writer = new MessageWriter(parse(def.schema, { ros2: true }));
    const callId = nextCall;
    nextCall += 1;
    pending.set(callId, { name, service });
    client.sendServiceCallRequest({ serviceId: service.id, callId, encoding: args.encoding || def.encoding,
      data: writer.writeMessage(request) });
  };

  client.on("error", (e) => {
    process.stderr.write(`connection error: ${e && e.message ? e.message : e}\n`);
    process.exit(1);
  });
  client.on("serverInfo", (info) => {
    print({ event: "serverInfo", capabilities: info.capabilities, supportedEncodings: info.supportedEncodings });
    for (const { topic, type } of args.advertise) {
      client.advertise({ topic, encoding: "cdr", schemaName: type });
    }
    started = true;
    callNext();
  });
  client.on("status", (s) => print({ event: "status", level: s.level, message: s.message }));
  client.on("time", (t) => {
    timesSeen += 1;
    if (timesSeen <= args.time) print({ event: "time", timestamp: t.timestamp.toString() });
    if (done()) finish();
  });
  client.on("advertiseServices", (list) => {
    for (const s of list) services.set(s.name, s);
    if (started && pending.size === 0) callNext();
  });
  const settle = (callId, event) => {
    const call = pending.get(callId);
    if (call === undefined) return;
    pending.delete(callId);
    print({ ...event(call), service: call.name });
    callsDone += 1;
    callNext();
  };
  client.on("serviceCallResponse", (r) => settle(r.callId, ({ service }) => {
    const reader = new MessageReader(parse(service.response.schema, { ros2: true }));
    const bytes = new Uint8Array(r.data.buffer, r.data.byteOffset, r.data.byteLength);
    return { event: "response", type: service.type, data: plain(reader.readMessage(bytes)) };
  }));
  client.on("serviceCallFailure", (f) => settle(f.callId, () => ({ event: "failure", message: f.message })));
}

main();
