// Optional dev check: read a dct log with the official TypeScript MCAP reader and compare its foxglove.*
// schemas with the published ones. Needs @mcap/core, @foxglove/wasm-lz4 (dct's chunks), fzstd (older
// logs and scene.mcap) and @foxglove/schemas from npm (not a dependency of dct; install them anywhere
// and point NODE_PATH at that node_modules):
//   npm install --prefix /tmp/fox-npm @mcap/core @foxglove/wasm-lz4 fzstd @foxglove/schemas
//   NODE_PATH=/tmp/fox-npm/node_modules node tests/js/check_log.mjs runs/<id>/log.mcap '/comm/delay.rows[2].delay_ms[0]' ...
import { readFile } from "node:fs/promises";
import { createRequire } from "node:module";

const require = createRequire(import.meta.url + "/../../../");
const { McapIndexedReader } = require("@mcap/core");
const fzstd = require("fzstd");
const decompressLZ4 = require("@foxglove/wasm-lz4");
await decompressLZ4.isLoaded;
const published = require("@foxglove/schemas/jsonschema");

const [logPath, ...paths] = process.argv.slice(2);
const bytes = await readFile(logPath);
const readable = {
  size: async () => BigInt(bytes.length),
  read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
};
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: {
    lz4: (data, size) => decompressLZ4(data, Number(size)),
    zstd: (data, size) => fzstd.decompress(data, new Uint8Array(Number(size))),
  },
});

// Every declared property of ours must exist in the published schema with the same type.
function compare(ours, theirs, where, problems) {
  for (const [name, field] of Object.entries(ours.properties ?? {})) {
    const other = theirs.properties?.[name];
    if (!other) { problems.push(`${where}.${name}: not in the published schema`); continue; }
    if (field.type !== other.type) problems.push(`${where}.${name}: ${field.type} vs ${other.type}`);
    if (field.type === "object") compare(field, other, `${where}.${name}`, problems);
    if (field.type === "array" && field.items?.type === "object") compare(field.items, other.items, `${where}.${name}[]`, problems);
  }
}

const problems = [];
for (const schema of reader.schemasById.values()) {
  if (!schema.name.startsWith("foxglove.") || schema.encoding !== "jsonschema") continue; // protobuf: the sdk's own
  const theirs = published[schema.name.slice("foxglove.".length)];
  if (!theirs) { problems.push(`${schema.name}: no such published schema`); continue; }
  compare(JSON.parse(new TextDecoder().decode(schema.data)), theirs, schema.name, problems);
}

const counts = {};
const last = {};
const decoder = new TextDecoder();
for await (const msg of reader.readMessages({ validateCrcs: true })) {
  const channel = reader.channelsById.get(msg.channelId);
  const schema = reader.schemasById.get(channel.schemaId);
  const key = `${channel.topic} (${schema.name})`;
  counts[key] = (counts[key] ?? 0) + 1;
  if (channel.messageEncoding !== "json") continue; // the 3D scene (protobuf) has no paths to print
  const value = JSON.parse(decoder.decode(msg.data));
  (last[channel.topic] ??= {})[value.env ?? 0] = value;
}
for (const [key, n] of Object.entries(counts).sort()) console.log(`${n.toString().padStart(7)}  ${key}`);

for (const path of paths) {
  const m = path.match(/^(\/[a-z0-9_/]+)(?:\{env==(\d+)\})?((?:\.[a-z_]+(?:\[\d+\])?)+)$/);
  if (!m) { problems.push(`${path}: not a path this check understands`); continue; }
  let value = last[m[1]]?.[m[2] ?? 0];
  for (const [, name, index] of m[3].matchAll(/\.([a-z_]+)(?:\[(\d+)\])?/g)) {
    value = value?.[name];
    if (index !== undefined) value = value?.[Number(index)];
  }
  if (typeof value !== "number") problems.push(`${path}: ${JSON.stringify(value)}`);
  else console.log(`${path} = ${value}`);
}
if (problems.length) { console.error(problems.join("\n")); process.exit(1); }
console.log("ok: every message read, CRCs valid, foxglove schemas match the published ones");
