// Reads a run's run.mcap with the official TypeScript MCAP reader (npm `@mcap/core`) and
// decodes every message with protobufjs from the schema in the file, as Foxglove does
// (`Root.fromDescriptor` of the schema record's FileDescriptorSet), then checks:
//
// - every channel's schema and messages are protobuf, and every message sets every field of
//   its message type (and of the messages in it);
// - /state has one sample per row of the run's trace.csv, each at its step and equal to the row.
//
// Prints one JSON line with what it found; exits 1 with the reasons when a check fails.
//
//     npm install @mcap/core protobufjs
//     node tests/js/check_mcap.mjs OUT_DIR
import { readFileSync } from "node:fs";
import { join } from "node:path";
import { createRequire } from "node:module";
import { McapStreamReader } from "@mcap/core";

const require = createRequire(join(process.cwd(), "package.json"));
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

const out = process.argv[2];
const failures = [];
const schemas = new Map();
const channels = new Map();
const byTopic = new Map();

// The fields of `msg` (of type `type`) that are not set, by path.
function unset(type, msg, at = "") {
  const missing = [];
  for (const f of type.fieldsArray) {
    if (!Object.prototype.hasOwnProperty.call(msg, f.name)) {
      missing.push(at + f.name);
    } else if (f.resolvedType instanceof protobuf.Type) {
      missing.push(...unset(f.resolvedType, msg[f.name], `${at}${f.name}.`));
    }
  }
  return missing;
}

const reader = new McapStreamReader();
reader.append(readFileSync(join(out, "run.mcap")));
for (let rec; (rec = reader.nextRecord()); ) {
  if (rec.type === "Schema") {
    if (rec.encoding !== "protobuf") failures.push(`schema ${rec.name} is ${rec.encoding}`);
    const root = protobuf.Root.fromDescriptor(descriptor.FileDescriptorSet.decode(rec.data));
    schemas.set(rec.id, root.lookupType(rec.name));
  } else if (rec.type === "Channel") {
    if (rec.messageEncoding !== "protobuf") failures.push(`${rec.topic} is ${rec.messageEncoding}`);
    channels.set(rec.id, { topic: rec.topic, type: schemas.get(rec.schemaId) });
  } else if (rec.type === "Message") {
    const { topic, type } = channels.get(rec.channelId);
    const msg = type.decode(rec.data);
    const missing = unset(type, msg);
    if (missing.length && failures.length < 20) {
      failures.push(`${topic} at ${rec.logTime} ns lacks ${missing.join(", ")}`);
    }
    if (!byTopic.has(topic)) byTopic.set(topic, []);
    byTopic.get(topic).push([rec.logTime, msg]);
  }
}

const lines = readFileSync(join(out, "trace.csv"), "utf8").trim().split("\n");
const header = lines[0].split(",");
const rows = lines.slice(1).map((l) => Object.fromEntries(l.split(",").map((v, i) => [header[i], v])));
const state = byTopic.get("/state") ?? [];
if (state.length !== rows.length) failures.push(`/state has ${state.length} samples, the trace ${rows.length} rows`);
const fields = schemas.size ? [...channels.values()].find((c) => c.topic === "/state").type.fieldsArray.map((f) => f.name) : [];
for (let k = 0; k < Math.min(state.length, rows.length); k++) {
  const [logTime, s] = state[k];
  const row = rows[k];
  if (Number(s.step) !== Number(row.step)) { failures.push(`/state sample ${k} is step ${s.step}`); break; }
  if (logTime !== BigInt(Math.round(Number(row.t) * 1e9))) { failures.push(`step ${row.step}: log time ${logTime}`); break; }
  const bad = fields.filter((f) => f !== "step" && s[f] !== Number(row[f]));
  if (bad.length) { failures.push(`step ${row.step}: /state differs from the trace in ${bad}`); break; }
}
const topics = Object.fromEntries([...byTopic].map(([t, v]) => [t, v.length]).sort());
console.log(JSON.stringify({ topics, state_samples: state.length, failures }));
process.exit(failures.length ? 1 : 0);
