#!/usr/bin/env node
// Open smcbench MCAP logs with Foxglove's TypeScript MCAP libraries and decode
// the first message of every channel (protobuf, json, and ROS 2 cdr/ros2msg).
//
// Usage: node check.mjs [--decode-all] [--values=N|all] FILE.mcap [FILE2.mcap ...]
//   --decode-all  decode every message, not just the first of each channel
//   --values=N    how many leading values of each array field to print (default 3)
//
// Prints one JSON line per file to stdout. For every file that fails to open
// or decode, prints one line "check.mjs: FILE: reason" to stderr; the exit
// status is 1 if any file failed, 2 on bad usage.

import { open } from "node:fs/promises";

import { parse as parseMessageDefinition } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { McapIndexedReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers, protobufFromBinaryDescriptor } from "@mcap/support";

const textDecoder = new TextDecoder("utf-8", { fatal: true });

// ---------------------------------------------------------------------------
// Message decoders. @mcap/support (1.x) ships no parseChannel helper, only
// loadDecompressHandlers() and the protobuf descriptor helpers, so this mirrors
// what Foxglove's parseChannel does for the two encodings smcbench writes.

function protobufDeserializer(schema) {
  if (schema == undefined || schema.encoding !== "protobuf") {
    throw new Error(
      `message encoding "protobuf" needs a schema with encoding "protobuf", got ${
        schema == undefined ? "no schema" : JSON.stringify(schema.encoding)
      }`,
    );
  }
  const root = protobufFromBinaryDescriptor(schema.data);
  root.resolveAll();
  const type = root.lookupType(schema.name);
  // Same call Foxglove's parseProtobufSchema makes: decode, then toObject with defaults.
  return (data) => type.toObject(type.decode(data), { defaults: true });
}

function jsonDeserializer(schema) {
  if (schema != undefined && schema.encoding !== "jsonschema") {
    throw new Error(
      `message encoding "json" needs a "jsonschema" schema or none, got ${JSON.stringify(schema.encoding)}`,
    );
  }
  if (schema != undefined) {
    JSON.parse(textDecoder.decode(schema.data)); // the schema itself must be valid JSON
  }
  return (data) => JSON.parse(textDecoder.decode(data));
}

function cdrDeserializer(schema) {
  // What Foxglove's parseChannel does for ROS 2 logs: the ros2msg text parsed by
  // @foxglove/rosmsg, the CDR bytes read by @foxglove/rosmsg2-serialization.
  if (schema == undefined || schema.encoding !== "ros2msg") {
    throw new Error(
      `message encoding "cdr" needs a schema with encoding "ros2msg", got ${
        schema == undefined ? "no schema" : JSON.stringify(schema.encoding)
      }`,
    );
  }
  const definitions = parseMessageDefinition(textDecoder.decode(schema.data), { ros2: true });
  const reader = new MessageReader(definitions);
  return (data) => reader.readMessage(data);
}

function parseChannel(channel, schema) {
  switch (channel.messageEncoding) {
    case "cdr":
      return cdrDeserializer(schema);
    case "protobuf":
      return protobufDeserializer(schema);
    case "json":
      return jsonDeserializer(schema);
    default:
      throw new Error(`unsupported message encoding ${JSON.stringify(channel.messageEncoding)}`);
  }
}

// ---------------------------------------------------------------------------
// Reporting helpers.

function isLong(v) {
  return v != null && typeof v === "object" && typeof v.low === "number" && typeof v.high === "number" && "unsigned" in v;
}

function jsTypeName(v) {
  if (v === null) return "null";
  if (Array.isArray(v)) {
    const inner = v.length > 0 ? jsTypeName(v[0]) : "empty";
    return `Array<${inner}>`;
  }
  if (isLong(v)) return "Long";
  if (ArrayBuffer.isView(v)) return v.constructor.name;
  if (typeof v === "object") return "object";
  return typeof v;
}

function scalarForJson(v) {
  if (typeof v === "bigint" || isLong(v)) return v.toString();
  if (typeof v === "number" && !Number.isFinite(v)) return String(v);
  if (v != null && typeof v === "object") return jsTypeName(v);
  return v;
}

function describeFields(msg, nValues) {
  const fields = {};
  for (const [name, value] of Object.entries(msg)) {
    const entry = { type: jsTypeName(value) };
    if (Array.isArray(value) || ArrayBuffer.isView(value)) {
      entry.length = value.length;
      entry.first = Array.from(value.slice(0, nValues), scalarForJson);
    } else if (value == null || typeof value !== "object" || isLong(value)) {
      entry.value = scalarForJson(value);
    }
    fields[name] = entry;
  }
  return fields;
}

// ---------------------------------------------------------------------------

async function checkFile(file, decompressHandlers, { decodeAll, nValues }) {
  const handle = await open(file, "r");
  try {
    const reader = await McapIndexedReader.Initialize({
      readable: new FileHandleReadable(handle),
      decompressHandlers,
    });

    const channels = [...reader.channelsById.values()]
      .sort((a, b) => a.id - b.id)
      .map((c) => {
        const schema = reader.schemasById.get(c.schemaId);
        return {
          id: c.id,
          topic: c.topic,
          messageEncoding: c.messageEncoding,
          schemaName: schema?.name ?? null,
          schemaEncoding: schema?.encoding ?? null,
        };
      });

    const stats = reader.statistics;
    let statistics = null;
    const messageCounts = {};
    if (stats) {
      statistics = {
        messageCount: stats.messageCount.toString(),
        chunkCount: String(stats.chunkCount),
        schemaCount: String(stats.schemaCount),
        channelCount: String(stats.channelCount),
        metadataCount: String(stats.metadataCount),
        messageStartTime: stats.messageStartTime.toString(),
        messageEndTime: stats.messageEndTime.toString(),
      };
      for (const [channelId, count] of stats.channelMessageCounts) {
        const topic = reader.channelsById.get(channelId)?.topic ?? `<unknown channel ${channelId}>`;
        messageCounts[topic] = ((BigInt(messageCounts[topic] ?? 0) + count)).toString();
      }
      if (stats.messageCount > 0n && reader.chunkIndexes.length === 0) {
        throw new Error(
          `statistics report ${stats.messageCount} messages but there are no chunk indexes ` +
            `(unchunked messages or missing chunk indexes cannot be read by McapIndexedReader)`,
        );
      }
    }

    const metadata = [];
    for (const name of new Set(reader.metadataIndexes.map((index) => index.name))) {
      // readMetadata({name}) yields every Metadata record with that name, in file order.
      for await (const record of reader.readMetadata({ name })) {
        metadata.push({ name: record.name, metadata: Object.fromEntries(record.metadata) });
      }
    }
    const expectedMetadata = Math.max(reader.metadataIndexes.length, stats?.metadataCount ?? 0);
    if (metadata.length !== expectedMetadata) {
      throw new Error(
        `read ${metadata.length} metadata records via metadata indexes, expected ${expectedMetadata} ` +
          `(${reader.metadataIndexes.length} metadata indexes, statistics metadataCount ${stats?.metadataCount ?? "n/a"})`,
      );
    }

    // One full pass over all messages (validates chunk CRCs, checks counts) that
    // decodes the first message of each channel (or every message with --decode-all).
    const deserializers = new Map();
    for (const c of reader.channelsById.values()) {
      try {
        deserializers.set(c.id, parseChannel(c, reader.schemasById.get(c.schemaId)));
      } catch (err) {
        throw new Error(`channel ${c.id} (${c.topic}): ${err.message}`);
      }
    }
    const decoded = {};
    const scanned = new Map();
    for await (const message of reader.readMessages({ validateCrcs: true })) {
      const n = (scanned.get(message.channelId) ?? 0n) + 1n;
      scanned.set(message.channelId, n);
      if (n !== 1n && !decodeAll) continue;
      const channel = reader.channelsById.get(message.channelId);
      const deserialize = deserializers.get(message.channelId);
      if (!channel || !deserialize) throw new Error(`message on unknown channel ${message.channelId}`);
      let msg;
      try {
        msg = deserialize(message.data);
      } catch (err) {
        throw new Error(`channel ${channel.id} (${channel.topic}) message ${n}: decode failed: ${err.message}`);
      }
      if (n === 1n) {
        decoded[channel.topic] = {
          channelId: channel.id,
          logTime: message.logTime.toString(),
          fields: describeFields(msg, nValues),
        };
      }
    }
    if (stats) {
      for (const [channelId, count] of stats.channelMessageCounts) {
        const got = scanned.get(channelId) ?? 0n;
        if (got !== count) {
          throw new Error(`channel ${channelId}: statistics say ${count} messages, readMessages yielded ${got}`);
        }
      }
    } else {
      for (const [channelId, count] of scanned) {
        const topic = reader.channelsById.get(channelId)?.topic ?? `<unknown channel ${channelId}>`;
        messageCounts[topic] = ((BigInt(messageCounts[topic] ?? 0) + count)).toString();
      }
    }

    return {
      file,
      profile: reader.header.profile,
      library: reader.header.library,
      channels,
      messageCounts,
      messageCountsSource: stats ? "statistics" : "scan",
      statistics,
      metadata,
      decoded,
    };
  } finally {
    await handle.close();
  }
}

async function main(argv) {
  const options = { decodeAll: false, nValues: 3 };
  const files = [];
  let badUsage = false;
  for (const arg of argv) {
    if (arg === "--decode-all") {
      options.decodeAll = true;
    } else if (arg.startsWith("--values=")) {
      const v = arg.slice("--values=".length);
      options.nValues = v === "all" ? Infinity : Number(v);
      badUsage ||= !(options.nValues >= 0 && (v === "all" || Number.isInteger(options.nValues)));
    } else if (arg.startsWith("-")) {
      badUsage = true;
    } else {
      files.push(arg);
    }
  }
  if (files.length === 0 || badUsage) {
    process.stderr.write("usage: node check.mjs [--decode-all] [--values=N|all] FILE.mcap [FILE2.mcap ...]\n");
    return 2;
  }
  const decompressHandlers = await loadDecompressHandlers();
  let failed = 0;
  for (const file of files) {
    try {
      const result = await checkFile(file, decompressHandlers, options);
      process.stdout.write(JSON.stringify(result) + "\n");
    } catch (err) {
      failed += 1;
      const reason = String(err?.message ?? err).replace(/\s+/g, " ").trim();
      process.stderr.write(`check.mjs: ${file}: ${reason}\n`);
    }
  }
  return failed > 0 ? 1 : 0;
}

process.exitCode = await main(process.argv.slice(2));
