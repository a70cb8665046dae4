// Reads one .mcap file with @mcap/core (indexed reader: summary + chunk indexes), decodes
// every message with @foxglove/rosmsg2-serialization from the ros2msg schema stored in the
// file (zstd and lz4 chunks through Foxglove's WebAssembly decompressors), and prints JSON: {profile, topics: {topic: {schema, encoding, count, metadata,
// messages: [...]}}} with bigints as strings. Usage: node read_bag.js FILE.mcap
"use strict";
const fs = require("fs");
const { McapIndexedReader } = require("@mcap/core");
const { parse } = require("@foxglove/rosmsg");
const { MessageReader } = require("@foxglove/rosmsg2-serialization");
const zstd = require("@foxglove/wasm-zstd");
const lz4 = require("@foxglove/wasm-lz4");

class FileReadable {
  constructor(path) { this.fd = fs.openSync(path, "r"); this.sz = BigInt(fs.fstatSync(this.fd).size); }
  async size() { return this.sz; }
  async read(offset, length) {
    const buf = Buffer.alloc(Number(length));
    fs.readSync(this.fd, buf, 0, Number(length), Number(offset));
    return new Uint8Array(buf.buffer, buf.byteOffset, buf.byteLength);
  }
}

function plain(v) {
  if (typeof v === "bigint") return v.toString();
  if (ArrayBuffer.isView(v)) return Array.from(v, plain);
  if (Array.isArray(v)) return v.map(plain);
  if (v && typeof v === "object") {
    const o = {};
    for (const [k, x] of Object.entries(v)) o[k] = plain(x);
    return o;
  }
  return v;
}

async function main() {
  await Promise.all([zstd.isLoaded, lz4.isLoaded]);
  const reader = await McapIndexedReader.Initialize({
    readable: new FileReadable(process.argv[2]),
    decompressHandlers: {
      zstd: (data, size) => zstd.decompress(data, Number(size)),
      lz4: (data, size) => lz4(data, Number(size)),
    },
  });
  const out = { profile: reader.header.profile, topics: {} };
  const decoders = new Map();
  for (const [id, ch] of reader.channelsById) {
    const schema = reader.schemasById.get(ch.schemaId);
    const text = new TextDecoder().decode(schema.data);
    decoders.set(id, new MessageReader(parse(text, { ros2: true })));
    out.topics[ch.topic] = { schema: schema.name, encoding: schema.encoding, count: 0,
      metadata: Object.fromEntries(ch.metadata), messages: [] };
  }
  for await (const m of reader.readMessages()) {
    const ch = reader.channelsById.get(m.channelId);
    const t = out.topics[ch.topic];
    t.count += 1;
    t.messages.push({ log_time: m.logTime.toString(), publish_time: m.publishTime.toString(),
      data: plain(decoders.get(m.channelId).readMessage(m.data)) });
  }
  process.stdout.write(JSON.stringify(out));
}

main().catch((e) => { console.error(e && e.stack ? e.stack : String(e)); process.exit(1); });
