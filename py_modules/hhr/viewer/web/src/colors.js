// The colour schemes of the thesis, as plain functions (unit-testable, used by the views).

const BLUE = [0, 0.2, 1], GREEN = [0, 0.8, 0.1], RED = [1, 0, 0], WHITE = [1, 1, 1];

function lerp(a, b, t) {
  return [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t];
}
const clamp01 = (x) => (x < 0 ? 0 : x > 1 ? 1 : x);

// Ch. 7.2.1: a target cell (required > 0) goes blue -> green as its dose
// paint/required goes 0 -> 1, then green -> red as it is overdosed up to twice
// the dose; a cell outside the target goes white -> red as paint reaches the
// typical correct dose (1.0). Writes r, g, b into out at offset o.
export function paintColor(paint, required, out, o) {
  // no allocation: called for every face of every paint state (20k faces at 10 Hz)
  let a, b, t;
  if (!(paint >= 0)) paint = 0;   // NaN / negative: no paint
  if (required > 0) {
    const d = paint / required;
    if (d <= 1) { a = BLUE; b = GREEN; t = d; } else { a = GREEN; b = RED; t = clamp01(d - 1); }
  } else {
    a = WHITE; b = RED; t = clamp01(paint);
  }
  out[o] = a[0] + (b[0] - a[0]) * t; out[o + 1] = a[1] + (b[1] - a[1]) * t; out[o + 2] = a[2] + (b[2] - a[2]) * t;
}

// Heatmap (ch. 8.3.2): 0 -> transparent, then blue (sparse) -> red (dense).
export function heatColor(t, out, o) {
  if (!(t > 0)) { out[o] = out[o + 1] = out[o + 2] = out[o + 3] = 0; return; }
  t = clamp01(t);
  const c = t < 0.5 ? lerp([0, 0.3, 1], [1, 0.9, 0], t * 2) : lerp([1, 0.9, 0], [1, 0, 0], t * 2 - 1);
  out[o] = Math.round(c[0] * 255); out[o + 1] = Math.round(c[1] * 255); out[o + 2] = Math.round(c[2] * 255);
  out[o + 3] = 200;
}

// Secondary view (ch. 8.3.3): the intersection circle, red (poorly placed) -> green (q = 1).
export function qualityColor(q) {
  return lerp(RED, GREEN, clamp01(q));
}

export { BLUE, GREEN, RED, WHITE };
