// The emoface FAP link in JavaScript: control messages (msgpack) and frame messages (range-coded FAP frames).
//
// A port of the Python reference decoder (protocol/codec.py, protocol/rangecoder.py, protocol/messages.py;
// wire format in protocol/SPEC.md). It runs unchanged in a browser and in node (plain ES module, no
// dependencies). Every number is an exact integer below 2^53, so the decoded FAP values are bit for bit
// those of the Python decoder (tests/test_js_parity.py checks it on random, real and synthesised streams).
//
//   const dec = new Decoder();
//   for (const ev of dec.receive(bytes)) {          // one websocket message (Uint8Array / ArrayBuffer)
//     if (ev.kind === "frame") draw(ev.held);       // Float64Array(68): FAP j at [j - 1], FAP units
//   }
//
// Events: {kind: "frame", index, time, values, mask, held, intra, mode}, {kind: "control", message},
// {kind: "loss", expectedSeq, gotSeq, messagesLost}, {kind: "resynced", index, framesLost}.
// A ?format=arkit stream carries {kind: "control", message: {type: "blendshapes", frame, w}} in place of
// frames: w a Uint8Array(52), w[k] / 255 the weight of ARKit's k-th blendshape (alphabetical order).
// receive() throws ProtocolError for a malformed or damaged message; the decoder then waits for the next
// intra frame (as the Python one does) and can be called again.

export class ProtocolError extends Error {
  constructor(message) {
    super(message);
    this.name = "ProtocolError";
  }
}

// ------------------------------------------------------------------ msgpack (the subset control messages use)

/** A msgpack float (kept apart from integers while validating: 1.0 is not a valid fap_quant). */
export class MsgFloat {
  constructor(value) {
    this.value = value;
  }
}

/** A msgpack extension value (no control message uses one; kept so a stray one is reported, not misread). */
export class MsgExt {
  constructor(type, data) {
    this.type = type;
    this.data = data;
  }
}

const MAX_DEPTH = 1024;
const utf8 = new TextDecoder("utf-8", { fatal: true });
const utf8enc = new TextEncoder();

class Reader {
  constructor(bytes, tagFloats) {
    this.b = bytes;
    this.v = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    this.pos = 0;
    this.tag = tagFloats;
  }
  need(n) {
    if (this.pos + n > this.b.length) throw new ProtocolError("control message is not valid msgpack: data end inside a value");
  }
  u8() {
    this.need(1);
    return this.b[this.pos++];
  }
  u16() {
    this.need(2);
    const x = this.v.getUint16(this.pos);
    this.pos += 2;
    return x;
  }
  u32() {
    this.need(4);
    const x = this.v.getUint32(this.pos);
    this.pos += 4;
    return x;
  }
  bytes(n) {
    this.need(n);
    const out = this.b.subarray(this.pos, this.pos + n);
    this.pos += n;
    return out;
  }
  str(n) {
    try {
      return utf8.decode(this.bytes(n));
    } catch (e) {
      if (e instanceof ProtocolError) throw e;
      throw new ProtocolError("control message is not valid msgpack: a string is not UTF-8");
    }
  }
  big(signed) {
    this.need(8);
    const x = signed ? this.v.getBigInt64(this.pos) : this.v.getBigUint64(this.pos);
    this.pos += 8;
    return Number.isSafeInteger(Number(x)) && BigInt(Number(x)) === x ? Number(x) : x;
  }
  float(x) {
    return this.tag ? new MsgFloat(x) : x;
  }
  array(n, depth) {
    const out = new Array(n);
    for (let i = 0; i < n; i++) out[i] = this.value(depth + 1);
    return out;
  }
  map(n, depth) {
    const out = Object.create(null);
    for (let i = 0; i < n; i++) {
      let k = this.value(depth + 1);
      if (k instanceof Uint8Array) k = "\u0000bin:" + Array.from(k, (x) => x.toString(16).padStart(2, "0")).join("");
      else if (typeof k !== "string") throw new ProtocolError(`control message is not valid msgpack: map keys must be strings, got ${typeName(k)}`);
      out[k] = this.value(depth + 1);
    }
    return out;
  }
  value(depth = 0) {
    if (depth > MAX_DEPTH) throw new ProtocolError("control message is not valid msgpack: nested too deeply");
    const t = this.u8();
    if (t <= 0x7f) return t;
    if (t >= 0xe0) return t - 256;
    if (t >= 0x80 && t <= 0x8f) return this.map(t & 0x0f, depth);
    if (t >= 0x90 && t <= 0x9f) return this.array(t & 0x0f, depth);
    if (t >= 0xa0 && t <= 0xbf) return this.str(t & 0x1f);
    switch (t) {
      case 0xc0: return null;
      case 0xc2: return false;
      case 0xc3: return true;
      case 0xc4: return this.bytes(this.u8()).slice();
      case 0xc5: return this.bytes(this.u16()).slice();
      case 0xc6: return this.bytes(this.u32()).slice();
      case 0xc7: case 0xc8: case 0xc9: {
        const n = t === 0xc7 ? this.u8() : t === 0xc8 ? this.u16() : this.u32();
        const type = this.v.getInt8((this.need(1), this.pos++));
        return new MsgExt(type, this.bytes(n).slice());
      }
      case 0xca: { this.need(4); const x = this.v.getFloat32(this.pos); this.pos += 4; return this.float(x); }
      case 0xcb: { this.need(8); const x = this.v.getFloat64(this.pos); this.pos += 8; return this.float(x); }
      case 0xcc: return this.u8();
      case 0xcd: return this.u16();
      case 0xce: return this.u32();
      case 0xcf: return this.big(false);
      case 0xd0: { this.need(1); return this.v.getInt8(this.pos++); }
      case 0xd1: { this.need(2); const x = this.v.getInt16(this.pos); this.pos += 2; return x; }
      case 0xd2: { this.need(4); const x = this.v.getInt32(this.pos); this.pos += 4; return x; }
      case 0xd3: return this.big(true);
      case 0xd4: case 0xd5: case 0xd6: case 0xd7: case 0xd8: {
        const n = 1 << (t - 0xd4);
        this.need(1);
        const type = this.v.getInt8(this.pos++);
        return new MsgExt(type, this.bytes(n).slice());
      }
      case 0xd9: return this.str(this.u8());
      case 0xda: return this.str(this.u16());
      case 0xdb: return this.str(this.u32());
      case 0xdc: return this.array(this.u16(), depth);
      case 0xdd: return this.array(this.u32(), depth);
      case 0xde: return this.map(this.u16(), depth);
      case 0xdf: return this.map(this.u32(), depth);
      default: throw new ProtocolError(`control message is not valid msgpack: reserved byte 0x${t.toString(16)}`);
    }
  }
}

function asBytes(data) {
  if (data instanceof Uint8Array) return data;
  if (data instanceof ArrayBuffer) return new Uint8Array(data);
  if (ArrayBuffer.isView(data)) return new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  throw new ProtocolError(`a message is bytes, got ${typeName(data)}`);
}

/** Decode one msgpack value that fills ``data`` exactly. ``tagFloats``: floats as MsgFloat. */
export function decodeMsgpack(data, { tagFloats = false } = {}) {
  const r = new Reader(asBytes(data), tagFloats);
  const v = r.value();
  if (r.pos !== r.b.length) throw new ProtocolError("control message has bytes after its msgpack map");
  return v;
}

/** msgpack bytes of a value: null, booleans, numbers (integers as ints, others float64; MsgFloat forces a float),
 *  strings, Uint8Array (bin), arrays, plain objects (maps; undefined fields left out). */
export function encodeMsgpack(value) {
  const out = [];
  const put = (...xs) => { for (const x of xs) out.push(x); };
  const be = (x, n) => { for (let i = n - 1; i >= 0; i--) out.push(Math.floor(x / 2 ** (8 * i)) & 0xff); };
  const f64 = (x) => { const b = new DataView(new ArrayBuffer(8)); b.setFloat64(0, x); for (let i = 0; i < 8; i++) out.push(b.getUint8(i)); };
  const enc = (v) => {
    if (v === null || v === undefined) return put(0xc0);
    if (v === false) return put(0xc2);
    if (v === true) return put(0xc3);
    if (v instanceof MsgFloat) { put(0xcb); return f64(v.value); }
    if (typeof v === "number") {
      if (!Number.isSafeInteger(v)) { put(0xcb); return f64(v); }
      if (v >= 0) {
        if (v <= 0x7f) return put(v);
        if (v <= 0xff) return put(0xcc, v);
        if (v <= 0xffff) { put(0xcd); return be(v, 2); }
        if (v <= 0xffffffff) { put(0xce); return be(v, 4); }
        put(0xcf); return be(v, 8);
      }
      if (v >= -32) return put(v + 256);
      if (v >= -128) return put(0xd0, v + 256);
      if (v >= -32768) { put(0xd1); return be(v + 65536, 2); }
      if (v >= -2147483648) { put(0xd2); return be(v + 4294967296, 4); }
      put(0xd3);
      const b = new DataView(new ArrayBuffer(8)); b.setBigInt64(0, BigInt(v));
      for (let i = 0; i < 8; i++) out.push(b.getUint8(i));
      return;
    }
    if (typeof v === "string") {
      const s = utf8enc.encode(v);
      const n = s.length;
      if (n <= 31) put(0xa0 | n);
      else if (n <= 0xff) put(0xd9, n);
      else if (n <= 0xffff) { put(0xda); be(n, 2); } else { put(0xdb); be(n, 4); }
      for (const x of s) out.push(x);
      return;
    }
    if (v instanceof Uint8Array) {
      const n = v.length;
      if (n <= 0xff) put(0xc4, n); else if (n <= 0xffff) { put(0xc5); be(n, 2); } else { put(0xc6); be(n, 4); }
      for (const x of v) out.push(x);
      return;
    }
    if (Array.isArray(v)) {
      const n = v.length;
      if (n <= 15) put(0x90 | n); else if (n <= 0xffff) { put(0xdc); be(n, 2); } else { put(0xdd); be(n, 4); }
      for (const x of v) enc(x);
      return;
    }
    if (typeof v === "object") {
      const keys = Object.keys(v).filter((k) => v[k] !== undefined);
      const n = keys.length;
      if (n <= 15) put(0x80 | n); else if (n <= 0xffff) { put(0xde); be(n, 2); } else { put(0xdf); be(n, 4); }
      for (const k of keys) { enc(k); enc(v[k]); }
      return;
    }
    throw new ProtocolError(`cannot encode ${typeName(v)} as msgpack`);
  };
  enc(value);
  return Uint8Array.from(out);
}

// ------------------------------------------------------------------ control messages (SPEC.md §3)

export const PROTOCOL_VERSION = 2;
export const SUPPORTED_VERSIONS = [2];
export const MAX_CONTROL_BYTES = 1 << 16;
/** Weights in a blendshapes message: ARKit's 52 blendshapes (profiles/arkit.py ARKIT_BLENDSHAPES order). */
export const BLENDSHAPE_COUNT = 52;

function typeName(v) {
  if (v === null || v === undefined) return "NoneType";
  if (v instanceof MsgFloat) return "float";
  if (typeof v === "boolean") return "bool";
  if (typeof v === "number" || typeof v === "bigint") return "int";
  if (typeof v === "string") return "str";
  if (v instanceof Uint8Array) return "bytes";
  if (Array.isArray(v)) return "list";
  if (v instanceof MsgExt) return "ExtType";
  if (typeof v === "object") return "dict";
  return typeof v;
}

const isMap = (v) => v !== null && typeof v === "object" && Object.getPrototypeOf(v) === null;
const isInt = (v) => (typeof v === "number" && Number.isInteger(v)) || typeof v === "bigint";
const codePoints = (s) => { let n = 0; for (const _ of s) n++; return n; };

function need(d, key, kind) {
  if (!(key in d)) throw new ProtocolError(`${kind} message needs a '${key}' field`);
  return d[key];
}
function get(d, key, dflt) {
  return key in d ? d[key] : dflt;
}
function checkStr(v, kind, key, { optional = false, maxLen = 1024 } = {}) {
  if ((v === null || v === undefined) && optional) return null;
  if (typeof v !== "string") throw new ProtocolError(`${kind}.${key} must be a string, got ${typeName(v)}`);
  const n = codePoints(v);
  if (n > maxLen) throw new ProtocolError(`${kind}.${key} is ${n} characters long; at most ${maxLen} are accepted`);
  return v;
}
function checkNum(v, kind, key, { lo = null, hi = null, optional = false } = {}) {
  if ((v === null || v === undefined) && optional) return null;
  let x;
  if (v instanceof MsgFloat) x = v.value;
  else if (typeof v === "number" || typeof v === "bigint") x = Number(v); // an int (tagged mode), or a checked float
  else throw new ProtocolError(`${kind}.${key} must be a number, got ${typeName(v)}`);
  if (!Number.isFinite(x)) throw new ProtocolError(`${kind}.${key} must be finite, got ${x}`);
  if ((lo !== null && x < lo) || (hi !== null && x > hi)) throw new ProtocolError(`${kind}.${key} = ${x} is out of range [${lo ?? "-inf"}, ${hi ?? "inf"}]`);
  return x;
}
function checkInt(v, kind, key, { lo = null, hi = null, optional = false } = {}) {
  if ((v === null || v === undefined) && optional) return null;
  if (!isInt(v)) throw new ProtocolError(`${kind}.${key} must be an integer, got ${typeName(v)}`);
  if ((lo !== null && v < lo) || (hi !== null && v > hi)) throw new ProtocolError(`${kind}.${key} = ${v} is out of range [${lo ?? "-inf"}, ${hi ?? "inf"}]`);
  return Number(v);
}
function checkFloatMap(v, kind, key, { optional = false } = {}) {
  if ((v === null || v === undefined) && optional) return null;
  if (!isMap(v)) throw new ProtocolError(`${kind}.${key} must be a map of names to numbers, got ${typeName(v)}`);
  const out = {};
  for (const k of Object.keys(v)) {
    if (k.startsWith("\u0000bin:")) throw new ProtocolError(`${kind}.${key} keys must be strings, got bytes`);
    out[k] = checkNum(v[k], kind, `${key}['${k}']`);
  }
  return out;
}
function checkFaps(v, kind) {
  if (!Array.isArray(v)) throw new ProtocolError(`${kind}.faps must be a list of FAP numbers 3..68, got ${typeName(v)}`);
  const out = v.map((x) => checkInt(x, kind, "faps[]", { lo: 3, hi: 68 }));
  for (let i = 1; i < out.length; i++) {
    if (out[i] <= out[i - 1]) throw new ProtocolError(`${kind}.faps must be strictly increasing FAP numbers, got [${out.join(", ")}]`);
  }
  return out;
}
const dropNull = (o) => { for (const k of Object.keys(o)) if (o[k] === null || o[k] === undefined) delete o[k]; return o; };

const MESSAGE_TYPES = {
  hello(d) {
    const k = "hello";
    const version = checkInt(need(d, "version", k), k, "version", { lo: 0 });
    if (!SUPPORTED_VERSIONS.includes(version)) {
      throw new ProtocolError(`hello declares protocol version ${version}; this decoder reads version(s) ${SUPPORTED_VERSIONS.join(", ")}`);
    }
    const fps = checkNum(need(d, "fps", k), k, "fps");
    const fapQuant = checkInt(need(d, "fap_quant", k), k, "fap_quant");
    const faps = checkFaps(need(d, "faps", k), k);
    const intra = checkInt(need(d, "intra_interval", k), k, "intra_interval");
    const fpm = checkInt(get(d, "frames_per_message", 1), k, "frames_per_message");
    const channel = checkStr(get(d, "channel", null), k, "channel", { optional: true });
    // the dataclass's own checks
    checkNum(fps, k, "fps", { lo: 1e-3, hi: 1000 });
    checkInt(fapQuant, k, "fap_quant", { lo: 1, hi: 31 });
    checkInt(intra, k, "intra_interval", { lo: 1, hi: 1 << 16 });
    checkInt(fpm, k, "frames_per_message", { lo: 1, hi: 1024 });
    return dropNull({ type: k, version, fps, fap_quant: fapQuant, faps, intra_interval: intra, frames_per_message: fpm, channel });
  },
  subscribe(d) {
    const channel = checkStr(need(d, "channel", "subscribe"), "subscribe", "channel");
    const versions = get(d, "versions", SUPPORTED_VERSIONS);
    if (!Array.isArray(versions) || versions.length === 0) throw new ProtocolError("subscribe.versions must be a non-empty list of protocol versions");
    return { type: "subscribe", channel, versions: versions.map((v) => checkInt(v, "subscribe", "versions[]", { lo: 0 })) };
  },
  unsubscribe(d) {
    return { type: "unsubscribe", channel: checkStr(need(d, "channel", "unsubscribe"), "unsubscribe", "channel") };
  },
  play(d) {
    const k = "play";
    const word = checkStr(need(d, "word", k), k, "word", { maxLen: 128 });
    if (!word.trim()) throw new ProtocolError("play.word must name an emotion word, got an empty string");
    const out = { type: k, word, intensity: checkNum(get(d, "intensity", 1.0), k, "intensity", { lo: 0, hi: 10 }) };
    out.onset = checkNum(get(d, "onset", 0.5), k, "onset", { lo: 0, hi: 3600 });
    out.apex = checkNum(get(d, "apex", 1.0), k, "apex", { lo: 0, hi: 3600 });
    out.offset = checkNum(get(d, "offset", 0.5), k, "offset", { lo: 0, hi: 3600 });
    out.channel = checkStr(get(d, "channel", null), k, "channel", { optional: true });
    out.profile = checkInt(get(d, "profile", null), k, "profile", { lo: 0, hi: 99, optional: true });
    return dropNull(out);
  },
  error(d) {
    const code = need(d, "code", "error");
    const message = need(d, "message", "error");
    return { type: "error", code: checkStr(code, "error", "code", { maxLen: 64 }), message: checkStr(message, "error", "message", { maxLen: 4096 }) };
  },
  stats(d) {
    const values = need(d, "values", "stats");
    if (!isMap(values)) throw new ProtocolError("stats.values must be a map");
    const out = {};
    for (const key of Object.keys(values)) {
      if (key.startsWith("\u0000bin:")) throw new ProtocolError("stats.values keys must be strings");
      const v = values[key];
      if (typeof v === "string") out[key] = v;
      else if (v instanceof MsgFloat && Number.isFinite(v.value)) out[key] = v.value;
      else if (isInt(v)) out[key] = Number(v);
      else throw new ProtocolError(`stats.values['${key}'] must be a finite number or a string, got ${v instanceof MsgFloat ? v.value : v}`);
    }
    return { type: "stats", values: out };
  },
  end(d) {
    return dropNull({
      type: "end",
      reason: checkStr(get(d, "reason", "end"), "end", "reason", { maxLen: 1024 }),
      frames: checkInt(get(d, "frames", null), "end", "frames", { lo: 0, optional: true }),
    });
  },
  beliefs(d) {
    const k = "beliefs";
    const emotions = need(d, "emotions", k);
    return dropNull({
      type: k,
      emotions: checkFloatMap(emotions, k, "emotions"),
      profiles: checkFloatMap(get(d, "profiles", null), k, "profiles", { optional: true }),
      frame: checkInt(get(d, "frame", null), k, "frame", { lo: 0, optional: true }),
      best: checkStr(get(d, "best", null), k, "best", { optional: true }),
    });
  },
  resync(d) {
    return dropNull({ type: "resync", channel: checkStr(get(d, "channel", null), "resync", "channel", { optional: true }) });
  },
  blendshapes(d) {
    // ?format=arkit (SPEC.md §3.1): w[k] = round(255 weight) of ARKit's 52 blendshapes, alphabetical order
    const k = "blendshapes";
    const frame = need(d, "frame", k);
    const w = need(d, "w", k);
    checkInt(frame, k, "frame", { lo: 0 });
    if (!(w instanceof Uint8Array)) {
      throw new ProtocolError(`${k}.w must be bytes (a msgpack bin of ${BLENDSHAPE_COUNT} weights, round(255 w) each), got ${typeName(w)}`);
    }
    if (w.length !== BLENDSHAPE_COUNT) {
      throw new ProtocolError(`${k}.w is ${w.length} bytes long; exactly ${BLENDSHAPE_COUNT} (one per ARKit blendshape) are accepted`);
    }
    return { type: k, frame: Number(frame), w };
  },
};

/** True if ``data`` starts like a msgpack map (a control message), not a frame message. */
export function isControl(data) {
  const b = asBytes(data);
  return b.length > 0 && ((b[0] >= 0x80 && b[0] <= 0x8f) || b[0] === 0xde || b[0] === 0xdf);
}

/** A validated control message as a plain object ``{type, ...fields}`` (the Python message's to_dict()). */
export function decodeMessage(data) {
  const b = asBytes(data);
  if (b.length > MAX_CONTROL_BYTES) throw new ProtocolError(`control message of ${b.length} bytes; at most ${MAX_CONTROL_BYTES} are accepted`);
  if (!isControl(b)) throw new ProtocolError("not a control message: a control message is a msgpack map (first byte 0x80-0x8f, 0xde or 0xdf)");
  const d = decodeMsgpack(b, { tagFloats: true });
  if (!isMap(d)) throw new ProtocolError(`a control message is a msgpack map, got ${typeName(d)}`);
  const kind = get(d, "type", null);
  if (kind === null) throw new ProtocolError("control message has no 'type' field");
  if (typeof kind !== "string") throw new ProtocolError(`control message 'type' must be a string, got ${typeName(kind)}`);
  const build = Object.prototype.hasOwnProperty.call(MESSAGE_TYPES, kind) ? MESSAGE_TYPES[kind] : null;
  if (!build) throw new ProtocolError(`unknown control message type '${kind}'; known types: ${Object.keys(MESSAGE_TYPES).sort().join(", ")}`);
  return build(d);
}

/** msgpack bytes of a control message given as ``{type, ...fields}`` (validated by decoding it back). */
export function encodeMessage(msg) {
  const bytes = encodeMsgpack(msg);
  decodeMessage(bytes);
  return bytes;
}

// ------------------------------------------------------------------ quantisation (SPEC.md §2)

export const Q_MAX = 32767;
/** MPEG-4 quant step of FAP j at [j - 1] (protocol/data/faps.csv). */
export const QUANT_STEP = Float64Array.from({ length: 68 }, (_, i) => {
  const j = i + 1;
  if (j <= 2) return 1;
  if (j === 3) return 4;
  if (j <= 13) return 2;
  if (j <= 22) return 1;
  if (j <= 26) return 128;
  if (j <= 30) return 1;
  if (j <= 36) return 2;
  if (j <= 38) return 1;
  if (j <= 42) return 2;
  if (j <= 46) return 1;
  if (j === 47) return 512;
  if (j <= 50) return 170;
  if (j <= 60) return 2;
  return 1;
});

// ------------------------------------------------------------------ LEB128 (SPEC.md §6)

export function readLeb128(b, pos, maxBytes = 5) {
  let value = 0;
  for (let k = 0; k < maxBytes; k++) {
    if (pos + k >= b.length) throw new ProtocolError(`truncated LEB128 varint at byte ${pos}: the data end after ${k} byte(s)`);
    const byte = b[pos + k];
    value += (byte & 0x7f) * 2 ** (7 * k);
    if (!(byte & 0x80)) {
      if (k && byte === 0) throw new ProtocolError(`overlong LEB128 varint at byte ${pos} (a redundant final 0x00 byte)`);
      return [value, pos + k + 1];
    }
  }
  throw new ProtocolError(`LEB128 varint at byte ${pos} is longer than ${maxBytes} bytes`);
}

/** The messages of a stream file (each prefixed by its LEB128 length), as Uint8Array views. */
export function splitMessages(data) {
  const b = asBytes(data);
  const out = [];
  let pos = 0;
  while (pos < b.length) {
    const start = pos;
    let n;
    [n, pos] = readLeb128(b, pos);
    if (n > 1 << 24) throw new ProtocolError(`message ${out.length} at byte ${start} claims ${n} bytes; at most ${1 << 24} are accepted`);
    if (pos + n > b.length) throw new ProtocolError(`message ${out.length} at byte ${start} claims ${n} bytes but only ${b.length - pos} remain (file cut short?)`);
    out.push(b.subarray(pos, pos + n));
    pos += n;
  }
  return out;
}

// ------------------------------------------------------------------ adaptive binary range decoder (SPEC.md §5.1)

const PROB_ONE = 65536;
const PROB_INIT = 32768;
const PROB_MIN = 32;
const RATE_LIMIT = 30;
const RATE = Int32Array.from({ length: RATE_LIMIT + 1 }, (_, n) => Math.floor(PROB_ONE / (n + 2)));
const TOP = 1 << 24;
const CODE_MOD = 2 ** 40;

/** Exact floor(a / b) of integers below 2^53 (b > 0). */
function fdiv(a, b) {
  let q = Math.floor(a / b);
  while (q * b > a) q -= 1;
  while ((q + 1) * b <= a) q += 1;
  return q;
}

/** Decodes bits of one message body; every model is an index into ``p`` / ``n`` (the decoder's Models). */
class RangeDecoder {
  constructor(data, pos, models) {
    this.data = data;
    this.start = pos;
    this.pos = pos;
    this.range = 0xffffffff;
    this.shifts = 0;
    this.wrapped = false;
    this.p = models.p;
    this.n = models.n;
    let code = 0;
    for (let i = 0; i < 4; i++) code = code * 256 + this.byte();
    this.code = code;
  }
  byte() {
    const p = this.pos++;
    return p < this.data.length ? this.data[p] : 0;
  }
  renorm() {
    while (this.range < TOP) {
      this.range *= 256;
      let c = this.code * 256 + this.byte();
      if (c >= CODE_MOD) {
        c %= CODE_MOD;
        this.wrapped = true;
      }
      this.code = c;
      this.shifts += 1;
    }
  }
  bit(m) {
    const P = this.p;
    let p = P[m];
    const n = this.n[m];
    // protocol v2: the likelier outcome (MPS: 1 when p >= 1/2) takes the lower sub-interval
    const mps = p >= PROB_INIT ? 1 : 0;
    const bound = (this.range >>> 16) * (mps ? p : PROB_ONE - p);
    let bit;
    if (this.code < bound) {
      this.range = bound;
      bit = mps;
    } else {
      this.code -= bound;
      this.range -= bound;
      bit = 1 - mps;
    }
    if (bit) p += ((PROB_ONE - p) * RATE[n]) >>> 16;
    else p -= (p * RATE[n]) >>> 16;
    P[m] = p < PROB_MIN ? PROB_MIN : p > PROB_ONE - PROB_MIN ? PROB_ONE - PROB_MIN : p;
    if (n < RATE_LIMIT) this.n[m] = n + 1;
    this.renorm();
    return bit;
  }
  bypass(nbits) {
    let value = 0;
    for (let i = 0; i < nbits; i++) {
      const half = Math.floor(this.range / 2);
      let bit;
      if (this.code < half) {
        this.range = half;
        bit = 1;
      } else {
        this.code -= half;
        this.range -= half;
        bit = 0;
      }
      value = value * 2 + bit;
      this.renorm();
    }
    return value;
  }
  /** The body must be exactly the canonical termination of what was decoded (damage is detected). */
  finish() {
    const total = 4 + this.shifts;
    const got = this.data.length - this.start;
    let expected = null;
    if (!this.wrapped) {
      // low = V - code, V = the first `total` body bytes (zero padded): the decoder's invariant
      let V = 0n;
      for (let i = 0; i < total; i++) {
        const p = this.start + i;
        V = (V << 8n) | BigInt(p < this.data.length ? this.data[p] : 0);
      }
      const low = V - BigInt(this.code);
      const rng = BigInt(this.range);
      for (let keep = 0; keep <= total; keep++) {
        const sh = BigInt(8 * (total - keep));
        const unit = 1n << sh;
        const v = ((low + unit - 1n) / unit) * unit;
        if (v < low + rng) {
          const bytes = new Uint8Array(keep);
          let x = v >> sh;
          for (let i = keep - 1; i >= 0; i--) {
            bytes[i] = Number(x & 0xffn);
            x >>= 8n;
          }
          expected = bytes;
          break;
        }
      }
    }
    let same = expected !== null && expected.length === got;
    for (let i = 0; same && i < got; i++) same = this.data[this.start + i] === expected[i];
    if (!same) {
      const n = expected === null ? -1 : expected.length;
      throw new ProtocolError(
        `damaged frame message: the range-coded body has ${got} byte(s) but decodes to a body of ` +
          (n < 0 ? "other bytes" : `${n} byte(s)${n === got ? " with different bytes" : ""}`),
      );
    }
  }
}

// ------------------------------------------------------------------ the frame codec's shared state (protocol/codec.py)

export const SEQ_MOD = 1 << 6; // 6 bits of the 1-byte header (protocol v2)
export const INTRA_FLAG = 0x40;
export const MAX_INDEX = 2 ** 31 - 1;
const SCALE_BITS = 12;
const MAX_SCALE = 2 ** 28;
const SHAPE_BITS = 13; // protocol/codec.py SHAPE_BITS
const SENT_SHIFT = SCALE_BITS + SHAPE_BITS; // scale shift of a sent shape
const MAG_PREFIX_MAX = 20;
const IDX_PREFIX_MAX = 26;
const SCALE_PREFIX_MAX = 22;
const CROSS_PRIOR = 1;
const R2_MIN = 64;
const CROSS_CLAMP = 255;
const CROSS_DECAY_AT = 1 << 20;
const COPY_PRIOR = 4;
const MORE_CTX = 8;
const HOLD = 0, VELOCITY = 1, SCALE = 2;
const MODE_NAMES = ["hold", "velocity", "scale"];

/** Every adaptive model of the frame syntax, as flat arrays; reset at intra frames. */
class Models {
  constructor(n) {
    let at = 0;
    const take = (k) => { const s = at; at += k; return s; };
    this.more = take(MORE_CTX);
    this.imask = take(2);
    this.ivalZero = take(2);
    this.ivalSign = take(2);
    this.ivalMag = take(MAG_PREFIX_MAX);
    this.step1 = take(1);
    this.stepMag = take(IDX_PREFIX_MAX);
    this.maskChanged = take(1);
    this.toggle = take(2);
    this.modeScale = take(3);
    this.modeVel = take(3);
    this.scaleZero = take(1);
    this.scaleSign = take(1);
    this.scaleMag = take(SCALE_PREFIX_MAX);
    this.allZero = take(3);
    this.shapeNew = take(1);
    this.shapeSame = take(1);
    this.shapeNz = take(1);
    this.shapeSign = take(1);
    this.zero = take(4 * n); // zero[p][c] = zero + 4p + c
    this.sign = take(3 * n);
    this.mag = take(MAG_PREFIX_MAX * n);
    this.p = new Int32Array(at);
    this.n = new Uint8Array(at);
    this.reset();
  }
  reset() {
    this.p.fill(PROB_INIT);
    this.n.fill(0);
  }
}

class State {
  constructor(faps) {
    this.faps = faps;
    this.n = faps.length;
    this.models = new Models(this.n);
    this.reset();
  }
  reset() {
    const n = this.n;
    this.models.reset();
    this.held = new Array(n).fill(0);
    this.prev = new Array(n).fill(0);
    this.prev2 = new Array(n).fill(0);
    this.mask = new Array(n).fill(false);
    this.lastNz = new Array(n).fill(0);
    this.sxy = new Float64Array(n * n);
    this.shape = new Array(n).fill(0);
    this.shapeNorm = 0;
    this.shapeShift = SCALE_BITS; // SCALE_BITS for the implicit shape (the largest frame), SENT_SHIFT for a sent one
    this.shapeSent = false; // a shape was sent since the intra frame: the largest frame no longer replaces it
    this.lastMode = HOLD;
    this.index = -1;
  }
  refs(mask) {
    const n = this.n, S = this.sxy;
    const out = new Array(n).fill(-1);
    for (let j = 0; j < n; j++) {
      if (!mask[j]) continue;
      const dj = S[j * n + j] + CROSS_PRIOR;
      let best = -1, bestK = -1;
      for (let k = j - 1; k >= 0; k--) {
        if (!mask[k] || S[k * n + k] <= 0) continue; // a reference needs energy: crossPred divides by it (SPEC.md 5.2)
        const s = S[j * n + k];
        const r2 = fdiv(256 * s * s, dj * (S[k * n + k] + CROSS_PRIOR));
        if (r2 > best) { best = r2; bestK = k; }
      }
      if (best >= R2_MIN) out[j] = bestK;
    }
    return out;
  }
  crossPred(j, k, ek) {
    const n = this.n;
    const den = this.sxy[k * n + k];
    return fdiv(2 * ek * this.sxy[j * n + k] + den, 2 * den);
  }
  updateScores(e) {
    const n = this.n, S = this.sxy, m = this.mask;
    if (n === 0) return;
    const c = new Array(n);
    for (let p = 0; p < n; p++) c[p] = m[p] ? Math.max(-CROSS_CLAMP, Math.min(CROSS_CLAMP, e[p])) : 0;
    let maxDiag = -Infinity;
    for (let j = 0; j < n; j++) {
      const cj = c[j];
      if (cj !== 0) for (let k = 0; k < n; k++) S[j * n + k] += cj * c[k];
      if (S[j * n + j] > maxDiag) maxDiag = S[j * n + j];
    }
    if (maxDiag >= CROSS_DECAY_AT) for (let i = 0; i < n * n; i++) S[i] = Math.floor(S[i] / 2);
  }
  initScoresIntra(q) {
    const n = this.n, m = this.mask, S = new Float64Array(n * n);
    for (let j = 0; j < n; j++) {
      if (!m[j] || q[j] === 0) continue;
      for (let k = 0; k < n; k++) if (m[k] && q[k] === q[j]) S[j * n + k] = COPY_PRIOR;
    }
    this.sxy = S;
  }
  /** floor((2^shift * SUM x*S + floor(N/2)) / N), N = SUM S^2; BigInt when 2^shift * SUM passes 2^53. */
  gain(x, shape, shift) {
    let num = 0, den = 0;
    for (let p = 0; p < this.n; p++) {
      if (shape[p]) {
        num += x[p] * shape[p];
        den += shape[p] * shape[p];
      }
    }
    if (den === 0) return 0;
    const scaled = num * 2 ** shift;
    if (Math.abs(scaled) + den < 2 ** 53) return fdiv(scaled + Math.floor(den / 2), den);
    const B = (BigInt(num) << BigInt(shift)) + BigInt(Math.floor(den / 2));
    const D = BigInt(den);
    let q = B / D; // truncates toward zero: make it floor
    if (B % D !== 0n && (B < 0n) !== (D < 0n)) q -= 1n;
    return Number(q);
  }
  predictedScale(shape, shift) {
    return 3 * this.gain(this.held, shape, shift) - 3 * this.gain(this.prev, shape, shift) + this.gain(this.prev2, shape, shift);
  }
  scaleUnit(shape, shift) {
    let m = 0;
    for (const v of shape) m = Math.max(m, Math.abs(v));
    return m ? Math.max(1, Math.floor(2 ** shift / (2 * m))) : 1;
  }
  base(mode, scale, shape, shift) {
    if (mode === HOLD) return this.held.slice();
    if (mode === VELOCITY) return this.held.map((h, p) => Math.max(-Q_MAX, Math.min(Q_MAX, 2 * h - this.prev[p])));
    const one = 2 ** shift, half = 2 ** (shift - 1);
    return shape.map((s) => Math.floor((scale * s + half) / one));
  }
  commit(q) {
    this.prev2 = this.prev;
    this.prev = this.held;
    this.held = q.slice();
    if (this.shapeSent) return;
    let norm = 0;
    for (const v of this.held) norm += Math.abs(v);
    if (norm > this.shapeNorm) {
      this.shape = this.held.slice();
      this.shapeNorm = norm;
    }
  }
}

function unsigned(rc, base, limit, what) {
  let n = 0;
  while (rc.bit(base + n)) {
    n += 1;
    if (n >= limit) throw new ProtocolError(`damaged frame message: ${what} prefix longer than ${limit - 1} bits`);
  }
  const low = n ? rc.bypass(n) : 0;
  return 2 ** n + low - 1;
}

function signed(rc, zero, sign, mag, what) {
  if (!rc.bit(zero)) return 0;
  const neg = rc.bit(sign);
  const m = unsigned(rc, mag, MAG_PREFIX_MAX, what);
  return neg ? -(m + 1) : m + 1;
}

function intraSyntax(rc, st) {
  const md = st.models, n = st.n;
  let prevBit = 1;
  const mask = new Array(n);
  for (let p = 0; p < n; p++) {
    const b = rc.bit(md.imask + prevBit);
    mask[p] = b === 1;
    prevBit = b;
  }
  st.mask = mask;
  const q = new Array(n).fill(0);
  let last = 0;
  for (let p = 0; p < n; p++) {
    if (!mask[p]) continue;
    const c = last !== 0 ? 1 : 0;
    const v = last + signed(rc, md.ivalZero + c, md.ivalSign + c, md.ivalMag, "intra value");
    if (Math.abs(v) > Q_MAX) throw new ProtocolError(`damaged frame message: F${st.faps[p]} decodes to ${v} steps, beyond ${Q_MAX}`);
    q[p] = v;
    last = v;
  }
  return q;
}

function applyIntra(st, q, index) {
  st.initScoresIntra(q);
  st.prev2 = q.slice();
  st.prev = q.slice();
  st.held = q.slice();
  st.shape = q.slice();
  st.shapeNorm = q.reduce((a, v) => a + Math.abs(v), 0);
  st.shapeShift = SCALE_BITS;
  st.shapeSent = false;
  st.index = index;
}

function pSyntax(rc, st) {
  const md = st.models, n = st.n;
  const step = rc.bit(md.step1) ? 1 : 2 + unsigned(rc, md.stepMag, IDX_PREFIX_MAX, "frame index step");
  const mask = st.mask.slice();
  if (rc.bit(md.maskChanged)) {
    let prevT = 0;
    for (let p = 0; p < n; p++) {
      const t = rc.bit(md.toggle + prevT);
      if (t) mask[p] = !mask[p];
      prevT = t;
    }
  }
  const lm = st.lastMode;
  const mode = rc.bit(md.modeScale + lm) ? SCALE : rc.bit(md.modeVel + lm) ? VELOCITY : HOLD;
  let scale = 0;
  let shape = st.shape, shift = st.shapeShift, sent = null;
  if (mode === SCALE) {
    if (rc.bit(md.shapeNew)) {
      sent = shape = shapeSyntax(rc, st, mask);
      shift = SENT_SHIFT;
    }
    const aPred = st.predictedScale(shape, shift);
    const unit = st.scaleUnit(shape, shift);
    const da = signed(rc, md.scaleZero, md.scaleSign, md.scaleMag, "scale correction");
    scale = aPred + da * unit;
    if (Math.abs(scale) > MAX_SCALE) throw new ProtocolError(`damaged frame message: scale ${scale} beyond ${MAX_SCALE}`);
  }
  const base = st.base(mode, scale, shape, shift);
  const refs = st.refs(mask);
  const q = st.held.slice();
  const e = new Array(n).fill(0);
  const nz = new Array(n).fill(0);
  const allZero = rc.bit(md.allZero + mode);
  for (let p = 0; p < n; p++) {
    if (!mask[p]) continue;
    const r = refs[p];
    const pred = r >= 0 ? st.crossPred(p, r, e[r]) : 0;
    let d = 0;
    if (!allZero) {
      const c = (pred ? 2 : 0) + st.lastNz[p];
      const sc = pred === 0 ? 0 : pred > 0 ? 1 : 2;
      d = signed(rc, md.zero + 4 * p + c, md.sign + 3 * p + sc, md.mag + MAG_PREFIX_MAX * p, "residual");
    }
    e[p] = pred + d;
    const v = base[p] + e[p];
    if (Math.abs(v) > Q_MAX) throw new ProtocolError(`damaged frame message: F${st.faps[p]} decodes to ${v} steps, beyond ${Q_MAX}`);
    q[p] = v;
    nz[p] = d !== 0 ? 1 : 0;
  }
  return { q, step, mode, e, mask, nz, shape: sent };
}

/** A sent shape: per masked position "same as the previous masked value", or zero, or sign + SHAPE_BITS bypass bits. */
function shapeSyntax(rc, st, mask) {
  const md = st.models;
  const out = new Array(st.n).fill(0);
  let last = 0;
  for (let p = 0; p < st.n; p++) {
    if (!mask[p]) continue;
    if (last !== 0 && rc.bit(md.shapeSame)) {
      out[p] = last;
      continue;
    }
    if (!rc.bit(md.shapeNz)) {
      out[p] = last = 0;
      continue;
    }
    const neg = rc.bit(md.shapeSign);
    const m = rc.bypass(SHAPE_BITS) + 1;
    out[p] = last = neg ? -m : m;
  }
  return out;
}

function applyP(st, r) {
  if (r.shape !== null) {
    st.shape = r.shape.slice();
    st.shapeNorm = r.shape.reduce((a, v) => a + Math.abs(v), 0);
    st.shapeShift = SENT_SHIFT;
    st.shapeSent = true;
  }
  st.mask = r.mask;
  for (let p = 0; p < st.n; p++) if (r.mask[p]) st.lastNz[p] = r.nz[p];
  st.updateScores(r.e);
  st.commit(r.q);
  st.lastMode = r.mode;
  st.index += r.step;
}

// ------------------------------------------------------------------ the decoder

/** Feed it every websocket message of a stream (hello first); it returns events. */
export class Decoder {
  constructor(versions = SUPPORTED_VERSIONS) {
    this.versions = versions.slice();
    this.config = null; // the hello (fps, fap_quant, faps, intra_interval, frames_per_message, channel)
    this.st = null;
    this.synced = false;
    this.expectedSeq = null;
    this.lost = false;
    this.lastIndex = null;
    this.frames = 0;
    this.skippedMessages = 0;
  }

  receive(data) {
    const b = asBytes(data);
    if (b.length === 0) throw new ProtocolError("empty message: neither a control message nor a frame message");
    if (isControl(b)) {
      const message = decodeMessage(b);
      if (message.type === "hello") {
        if (!this.versions.includes(message.version)) {
          throw new ProtocolError(`hello declares protocol version ${message.version}; this decoder reads [${this.versions.join(", ")}]`);
        }
        this.start(message);
      }
      return [{ kind: "control", message }];
    }
    if (b[0] & 0x80) {
      throw new ProtocolError(`unknown message kind: first byte 0x${b[0].toString(16).padStart(2, "0")} is neither a msgpack map (control) nor 0x00-0x7f (frame message)`);
    }
    if (this.config === null) throw new ProtocolError("frame message before the hello: a stream starts with a hello control message");
    const head = b[0]; // protocol v2: 1-byte header 0 I s5..s0
    const intra = (head & INTRA_FLAG) !== 0;
    const seq = head & (SEQ_MOD - 1);
    const events = [];
    if (this.expectedSeq !== null && seq !== this.expectedSeq) {
      const lost = (((seq - this.expectedSeq) % SEQ_MOD) + SEQ_MOD) % SEQ_MOD;
      events.push({ kind: "loss", expectedSeq: this.expectedSeq, gotSeq: seq, messagesLost: lost });
      this.synced = false;
      this.lost = true;
    }
    this.expectedSeq = (seq + 1) % SEQ_MOD;
    if (!intra && !this.synced) {
      this.skippedMessages += 1;
      return events;
    }
    let frames;
    try {
      frames = this.decode(b, intra);
    } catch (exc) {
      this.synced = false;
      this.lost = true;
      if (exc instanceof ProtocolError) throw exc;
      throw new ProtocolError(`damaged frame message: ${exc && exc.message}`);
    }
    if (intra && this.lost && frames.length) {
      const gap = this.lastIndex !== null ? frames[0].index - (this.lastIndex + 1) : 0;
      events.push({ kind: "resynced", index: frames[0].index, framesLost: Math.max(gap, 0) });
    }
    this.lost = false;
    this.synced = true;
    if (frames.length) this.lastIndex = frames[frames.length - 1].index;
    this.frames += frames.length;
    for (const f of frames) events.push(f);
    return events;
  }

  start(hello) {
    this.config = hello;
    this.st = new State(hello.faps);
    this.steps = Float64Array.from(QUANT_STEP, (s) => s * hello.fap_quant);
    this.synced = false;
    this.expectedSeq = null;
    this.lost = false;
    this.lastIndex = null;
  }

  decode(b, intra) {
    const cfg = this.config, st = this.st;
    let pos = 1, index = 0;
    if (intra) {
      [index, pos] = readLeb128(b, 1);
      if (index > MAX_INDEX) throw new ProtocolError(`intra frame index ${index} beyond ${MAX_INDEX}`);
      if (this.lastIndex !== null && index <= this.lastIndex) {
        throw new ProtocolError(`intra frame index ${index} does not follow ${this.lastIndex}: indices must increase`);
      }
    }
    const rc = new RangeDecoder(b, pos, st.models);
    const raw = [];
    let k = 0;
    for (;;) {
      if (k === 0 && intra) {
        st.reset();
        const q = intraSyntax(rc, st);
        applyIntra(st, q, index);
        raw.push([index, q, st.mask.slice(), true, "intra"]);
      } else {
        const r = pSyntax(rc, st);
        applyP(st, r);
        if (st.index > MAX_INDEX) throw new ProtocolError(`damaged frame message: frame index ${st.index} beyond ${MAX_INDEX}`);
        raw.push([st.index, st.held.slice(), st.mask.slice(), false, MODE_NAMES[r.mode]]);
      }
      k += 1;
      if (k >= cfg.frames_per_message) break; // a full message ends without the flag
      if (!rc.bit(st.models.more + Math.min(k, MORE_CTX - 1))) break;
    }
    rc.finish();
    const out = [];
    for (const [idx, q, mask, isIntra, mode] of raw) {
      const held = new Float64Array(68);
      const values = new Float64Array(68);
      const m = new Uint8Array(68);
      for (let p = 0; p < st.n; p++) {
        const j = cfg.faps[p] - 1;
        held[j] = q[p] * this.steps[j];
        if (mask[p]) {
          m[j] = 1;
          values[j] = held[j];
        }
      }
      out.push({ kind: "frame", index: idx, time: idx / cfg.fps, values, mask: m, held, intra: isIntra, mode });
    }
    return out;
  }
}
