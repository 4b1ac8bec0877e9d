// Node side of tests/test_js_parity.py: decode streams (and deform faces) with the browser's own modules.
//
//   node tests/js/decoder_parity.mjs < job.json > result.json
//
// job.json: {"streams": [{"name": s, "messages": [base64, ...]}, ...],
//            "msgpack": [base64, ...],                       (decodeMessage of each)
//            "deform": {"model": path, "frames": [{"values": [68], "mask": [68 bools]}, ...]}}
// result:   {"streams": [{"name", "results": [{"events": [...]} | {"error": text}, ...]}],
//            "msgpack": [{"message": {...}} | {"error": text}], "deform": [[[x, y, z], ...], ...],
//            "quant_step": [68]}
// Frame events carry q (quantised held values, integers), values, held, mask, index, time, intra, mode.

import { readFileSync } from "node:fs";
import { Decoder, decodeMessage, QUANT_STEP } from "../../client/web/decoder.js";
import { FaceModel } from "../../client/web/face.js";

const job = JSON.parse(readFileSync(0, "utf8"));
const b64 = (s) => new Uint8Array(Buffer.from(s, "base64"));
const out = { quant_step: Array.from(QUANT_STEP) };

function event(ev, dec) {
  if (ev.kind === "control") return { kind: "control", message: plain(ev.message) };
  if (ev.kind !== "frame") return ev;
  const steps = dec.steps;
  return {
    kind: "frame",
    index: ev.index,
    time: ev.time,
    intra: ev.intra,
    mode: ev.mode,
    mask: Array.from(ev.mask, (x) => x === 1),
    values: Array.from(ev.values),
    held: Array.from(ev.held),
    q: Array.from(ev.held, (v, j) => Math.round(v / steps[j])),
  };
}

// A control message as JSON: bin fields (Uint8Array, e.g. blendshapes.w) as lists of byte values.
const plain = (msg) => JSON.parse(JSON.stringify(msg, (_, v) => (v instanceof Uint8Array ? Array.from(v) : v)));

if (job.streams) {
  out.streams = job.streams.map((s) => {
    const dec = new Decoder();
    const results = s.messages.map((m) => {
      try {
        return { events: dec.receive(b64(m)).map((ev) => event(ev, dec)) };
      } catch (exc) {
        if (exc.name !== "ProtocolError") throw exc; // a bug, not a refusal: fail loudly
        return { error: exc.message };
      }
    });
    return { name: s.name, results };
  });
}

if (job.msgpack) {
  out.msgpack = job.msgpack.map((m) => {
    try {
      return { message: plain(decodeMessage(b64(m))) };
    } catch (exc) {
      if (exc.name !== "ProtocolError") throw exc;
      return { error: exc.message };
    }
  });
}

if (job.deform) {
  const model = new FaceModel(JSON.parse(readFileSync(job.deform.model, "utf8")));
  out.deform = job.deform.frames.map((f) => {
    const p = model.deform(Float64Array.from(f.values), f.mask ? Uint8Array.from(f.mask, (x) => (x ? 1 : 0)) : null);
    const rows = [];
    for (let v = 0; v < model.nVertices; v++) rows.push([p[3 * v], p[3 * v + 1], p[3 * v + 2]]);
    return rows;
  });
}

process.stdout.write(JSON.stringify(out));
