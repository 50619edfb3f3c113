#!/usr/bin/env node
// A Foxglove WebSocket client independent of foxglove-sdk: @foxglove/ws-protocol's FoxgloveClient over the
// `ws` package, payloads decoded per the advertised schema encoding (protobuf: protobufjs from the channel's
// FileDescriptorSet; json: JSON.parse).
//
//   node client.js ws://127.0.0.1:8765 /stereo/left/image_raw /viz/scene ...
//
// Prints one JSON line per event on stdout: {"event":"advertise","channels":[{topic,encoding,schemaName,
// schemaEncoding}]}, then {"event":"message","topic":...,"schemaName":...,"message":{...}} for every message
// of the topics asked for (byte fields replaced by {"bytes": length}). Runs until killed or --seconds=N.
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

const args = process.argv.slice(2);
const seconds = Number((args.find((a) => a.startsWith("--seconds=")) || "--seconds=0").split("=")[1]);
const [url, ...topics] = args.filter((a) => !a.startsWith("--"));
if (!url) {
  console.error("usage: node client.js ws://host:port topic...");
  process.exit(2);
}

function emit(obj) {
  process.stdout.write(JSON.stringify(obj) + "\n");
}

function shrink(value) {
  // bytes fields (image data) would flood the output: their length is enough
  if (value instanceof Uint8Array || Buffer.isBuffer(value)) return { bytes: value.length };
  if (Array.isArray(value)) return value.map(shrink);
  if (value && typeof value === "object") {
    const out = {};
    for (const [k, v] of Object.entries(value)) out[k] = shrink(v);
    return out;
  }
  return value;
}

function decoderFor(channel) {
  if (channel.encoding === "protobuf" && channel.schemaEncoding === "protobuf") {
    const bytes = Buffer.from(channel.schema, "base64");
    const root = protobuf.Root.fromDescriptor(descriptor.FileDescriptorSet.decode(bytes));
    const type = root.lookupType(channel.schemaName);
    return (data) => type.toObject(type.decode(data), { longs: Number, enums: String, defaults: true });
  }
  if (channel.encoding === "json") {
    const text = new TextDecoder();
    return (data) => JSON.parse(text.decode(data));
  }
  throw new Error(`${channel.topic}: no decoder for encoding ${channel.encoding} / ${channel.schemaEncoding}`);
}

// foxglove-sdk's server speaks the published protocol under the name "foxglove.sdk.v1" (the same messages as
// "foxglove.websocket.v1", renamed by Foxglove in 2025); ws-protocol >= 0.7.5 leaves the name to the socket.
const SUBPROTOCOL = "foxglove.sdk.v1";
const client = new FoxgloveClient({ ws: new WebSocket(url, [SUBPROTOCOL]) });
const bySubscription = new Map();
client.on("error", (err) => {
  console.error(`client: ${err && err.message ? err.message : err}`);
  process.exit(1);
});
client.on("close", () => process.exit(closing ? 0 : 3));
client.on("serverInfo", (info) => emit({ event: "serverInfo", name: info.name, capabilities: info.capabilities }));
client.on("advertise", (channels) => {
  emit({
    event: "advertise",
    channels: channels.map((c) => ({ topic: c.topic, encoding: c.encoding, schemaName: c.schemaName,
                                      schemaEncoding: c.schemaEncoding })),
  });
  for (const channel of channels) {
    if (!topics.includes(channel.topic)) continue;
    const id = client.subscribe(channel.id);
    bySubscription.set(id, { channel, decode: decoderFor(channel) });
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const sub = bySubscription.get(subscriptionId);
  if (!sub) return;
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  let message;
  try {
    message = shrink(sub.decode(bytes));
  } catch (err) {
    emit({ event: "error", topic: sub.channel.topic, error: String(err) });
    return;
  }
  emit({ event: "message", topic: sub.channel.topic, schemaName: sub.channel.schemaName,
         logTime: Number(timestamp), message });
});
let closing = false;
function stop(code) {
  closing = true;
  client.close();
  setTimeout(() => process.exit(code), 50);
}
process.on("SIGTERM", () => stop(0));
process.on("SIGINT", () => stop(0));
if (seconds > 0) setTimeout(() => stop(0), seconds * 1000);
