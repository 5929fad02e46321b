// Frames from hhr-viewer (py_modules/hhr/viewer/encode.py; keep in step, PROTOCOL_VERSION).
export const PROTOCOL_VERSION = 1;
const REQ_UINT8 = 1;
const HEADER_BYTES = 40; // struct "<4sIdIBBHffff"

// Binary paint-state frame -> {id, u, n, mesh, paint: Float32Array, required: Float32Array|Uint8Array, ...}
export function decodePaint(buf) {
  const dv = new DataView(buf);
  const magic = String.fromCharCode(dv.getUint8(0), dv.getUint8(1), dv.getUint8(2), dv.getUint8(3));
  if (magic !== 'HPS1') throw new Error(`not a paint frame (magic ${magic})`);
  const id = dv.getUint32(4, true);
  const u = dv.getFloat64(8, true);
  const n = dv.getUint32(16, true);
  const enc = dv.getUint8(20);
  const mlen = dv.getUint8(21);
  const coverage = dv.getFloat32(24, true), mse = dv.getFloat32(28, true);
  const overspray = dv.getFloat32(32, true), score = dv.getFloat32(36, true);
  const mesh = new TextDecoder().decode(new Uint8Array(buf, HEADER_BYTES, mlen));
  let off = HEADER_BYTES + mlen + ((4 - (mlen % 4)) % 4);
  const need = off + 4 * n + (enc === REQ_UINT8 ? n : 4 * n);
  if (buf.byteLength < need) throw new Error(`paint frame: ${buf.byteLength} bytes, need ${need} for ${n} cells`);
  const paint = new Float32Array(buf, off, n);
  off += 4 * n;
  const required = enc === REQ_UINT8 ? new Uint8Array(buf, off, n) : new Float32Array(buf, off, n);
  return { t: 'paint', ch: 'PAINT_STATE', id, u, n, mesh, paint, required, coverage, mse, overspray, score };
}
