// The task views, each a THREE.Group in the mocap world frame (z up, m).
import * as THREE from 'three';
import { LineSegments2 } from 'three/examples/jsm/lines/LineSegments2.js';
import { LineSegmentsGeometry } from 'three/examples/jsm/lines/LineSegmentsGeometry.js';
import { LineMaterial } from 'three/examples/jsm/lines/LineMaterial.js';
import { paintColor, heatColor, qualityColor, GREEN, RED } from './colors.js';

const v3 = (a) => new THREE.Vector3(a[0], a[1], a[2]);
const _w1 = new THREE.Vector3(), _w2 = new THREE.Vector3();

// ---------------------------------------------------------------- spray (ch. 7.2.1)
export class PaintView {
  constructor(meshDef) {
    this.id = meshDef.id;
    const V = meshDef.vertices, F = meshDef.faces;
    this.n = F.length;
    const pos = new Float32Array(this.n * 9);
    for (let i = 0; i < this.n; i++) {
      for (let k = 0; k < 3; k++) {
        const v = V[F[i][k]];
        pos.set(v, i * 9 + k * 3);
      }
    }
    // 8-bit colours (normalised): a quarter of the upload of float ones at each update. RGBA,
    // alpha always 1: a 3-byte vertex format is not one Vulkan offers, so ANGLE (SwiftShader)
    // converts the whole buffer after each upload (make bench-viewer: paint frames 72 -> 53 ms).
    this.colors = new Uint8Array(this.n * 12).fill(217);   // light grey: no paint state yet
    for (let k = 3; k < this.colors.length; k += 4) this.colors[k] = 255;
    this.faceRgb = new Float32Array(this.n * 3).fill(0.85);
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    this.colorAttr = new THREE.BufferAttribute(this.colors, 4, true);
    this.colorAttr.setUsage(THREE.DynamicDrawUsage);
    g.setAttribute('color', this.colorAttr);
    g.computeBoundingBox();
    // Unlit: the colour is the information, lighting would change it with the view.
    this.object = new THREE.Mesh(g, new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.DoubleSide }));
    this.object.name = `paint:${this.id}`;
    this.state = null;
  }

  apply(ps) {
    if (ps.n !== this.n) throw new Error(`paint state for ${ps.mesh}: ${ps.n} cells, mesh has ${this.n} faces`);
    const c = this.faceRgb, col = this.colors, p = ps.paint, r = ps.required;
    // Only the faces whose 8-bit colour changed are written, and only the range
    // between the first and the last of them is uploaded (a spray pass changes a
    // band of the mesh, not all of it).
    let lo = -1, hi = -1;
    for (let i = 0; i < this.n; i++) {
      paintColor(p[i], r[i], c, i * 3);
      const o = i * 12, a = Math.round(c[i * 3] * 255), b = Math.round(c[i * 3 + 1] * 255), d = Math.round(c[i * 3 + 2] * 255);
      if (col[o] === a && col[o + 1] === b && col[o + 2] === d) continue;
      col[o] = col[o + 4] = col[o + 8] = a;
      col[o + 1] = col[o + 5] = col[o + 9] = b;
      col[o + 2] = col[o + 6] = col[o + 10] = d;
      if (lo < 0) lo = i;
      hi = i;
    }
    if (lo >= 0) {
      this.colorAttr.clearUpdateRanges();
      this.colorAttr.addUpdateRange(lo * 12, (hi - lo + 1) * 12);
      this.colorAttr.needsUpdate = true;
    }
    this.changed = lo < 0 ? 0 : hi - lo + 1;   // faces in the uploaded range
    this.state = { mesh: ps.mesh, n: ps.n, u: ps.u, id: ps.id, coverage: ps.coverage, mse: ps.mse,
                   overspray: ps.overspray, score: ps.score, changed: this.changed };
    return lo >= 0;
  }

  faceCentre(i, V, F) {
    const a = V[F[i][0]], b = V[F[i][1]], c = V[F[i][2]];
    return [(a[0] + b[0] + c[0]) / 3, (a[1] + b[1] + c[1]) / 3, (a[2] + b[2] + c[2]) / 3];
  }
}

// ---------------------------------------------------------------- drawing lines (ch. 8.3.1)
// A polyline with its cumulative arc length, split at the completion points.
class Polyline {
  constructor(points) {
    this.pts = points.map(v3);
    this.cum = [0];
    for (let i = 1; i < this.pts.length; i++) this.cum.push(this.cum[i - 1] + this.pts[i].distanceTo(this.pts[i - 1]));
    this.length = this.cum[this.cum.length - 1];
  }
  at(s) {   // point at arc length s
    let i = 1;
    while (i < this.cum.length - 1 && this.cum[i] < s) i++;
    const seg = this.cum[i] - this.cum[i - 1];
    const t = seg > 0 ? (s - this.cum[i - 1]) / seg : 0;
    return this.pts[i - 1].clone().lerp(this.pts[i], Math.min(1, Math.max(0, t)));
  }
  // segments [a, b] in arc length, as flat [x,y,z, x,y,z, ...] pairs
  segments(a, b, out) {
    if (b <= a) return;
    let prev = this.at(a);
    for (let i = 1; i < this.cum.length; i++) {
      if (this.cum[i] <= a) continue;
      if (this.cum[i] >= b) break;
      out.push(prev.x, prev.y, prev.z, this.pts[i].x, this.pts[i].y, this.pts[i].z);
      prev = this.pts[i];
    }
    const end = this.at(b);
    out.push(prev.x, prev.y, prev.z, end.x, end.y, end.z);
  }
}

export class LinesView {
  constructor(lines, widthPx = 4) {
    this.object = new THREE.Group();
    this.object.name = 'lines';
    this.material = new LineMaterial({ vertexColors: true, linewidth: widthPx, worldUnits: false });
    this.lines = new Map();
    for (const l of lines) {
      const poly = new Polyline(l.points);
      const obj = new LineSegments2(new LineSegmentsGeometry(), this.material);
      obj.name = `line:${l.id}`;
      this.object.add(obj);
      const entry = { id: l.id, poly, obj, sc: 0, ec: 0, done: false, u: null };
      this.lines.set(l.id, entry);
      this._rebuild(entry);
    }
  }

  setResolution(w, h) { this.material.resolution.set(w, h); }

  // eq. 8.3-8.4: drawn from the start up to sc, from the end back to ec; the rest is to draw
  _rebuild(e) {
    const L = e.poly.length, pos = [], col = [];
    const a = e.done ? L : Math.min(L, Math.max(0, e.sc) * L);
    const b = e.done ? L : Math.max(a, L - Math.max(0, e.ec) * L);
    const add = (s0, s1, c) => {
      const before = pos.length;
      e.poly.segments(s0, s1, pos);
      for (let i = before; i < pos.length; i += 3) col.push(c[0], c[1], c[2]);
    };
    add(0, a, GREEN);
    add(a, b, RED);
    add(b, L, GREEN);
    const g = new LineSegmentsGeometry();
    g.setPositions(pos);
    g.setColors(col);
    e.obj.geometry.dispose();
    e.obj.geometry = g;
  }

  apply(m) {
    const e = this.lines.get(m.l);
    if (!e) return false;   // a line the scene does not have: counted by the caller
    e.sc = m.sc ?? 0; e.ec = m.ec ?? 0; e.done = !!m.done; e.u = m.u;
    this._rebuild(e);
    return true;
  }

  progress() {
    const out = {};
    for (const [id, e] of this.lines) out[id] = [e.sc, e.ec, e.done];
    return out;
  }

  snapshot() {
    return [...this.lines.values()].map((e) => {
      const drawn = e.done ? 1 : Math.min(1, Math.max(0, e.sc) + Math.max(0, e.ec));
      return { id: e.id, sc: e.sc, ec: e.ec, done: e.done, green: drawn, red: 1 - drawn, length: e.poly.length };
    });
  }
}

// ---------------------------------------------------------------- heatmap (ch. 8.3.2)
// The density of the still-to-draw line length per pixel of the work plane. hhr-viewer
// computes it with the octree's radius query and stepping along the lines
// (py_modules/hhr/viewer/heatmap.py) and sends it as a "heat" frame; the page colours it.
export class HeatmapView {
  constructor(scene) {
    const hm = scene.heatmap, wp = scene.work_plane;
    this.nx = hm.nx; this.ny = hm.ny; this.cell = hm.cell_m;
    this.o = v3(hm.origin); this.xa = v3(wp.x_axis); this.ya = v3(wp.y_axis);
    this.density = new Float64Array(this.nx * this.ny);   // x major: density[i * ny + j]
    this.pixels = new Uint8Array(this.nx * this.ny * 4);
    this.texture = new THREE.DataTexture(this.pixels, this.nx, this.ny, THREE.RGBAFormat);
    this.texture.magFilter = THREE.NearestFilter;
    this.texture.minFilter = THREE.NearestFilter;
    const W = this.nx * this.cell, H = this.ny * this.cell;
    const c = [this.o, this.o.clone().addScaledVector(this.xa, W),
               this.o.clone().addScaledVector(this.xa, W).addScaledVector(this.ya, H),
               this.o.clone().addScaledVector(this.ya, H)];
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(c.flatMap((p) => [p.x, p.y, p.z])), 3));
    g.setAttribute('uv', new THREE.BufferAttribute(new Float32Array([0, 0, 1, 0, 1, 1, 0, 1]), 2));
    g.setIndex([0, 1, 2, 0, 2, 3]);
    this.object = new THREE.Mesh(g, new THREE.MeshBasicMaterial({ map: this.texture, transparent: true,
      side: THREE.DoubleSide, depthWrite: false }));
    this.object.name = 'heatmap';
    this.max = 0;      // the full task's densest pixel (from the server): colours fade as lines get drawn
    this.u = null;
    this.apply(null);
  }

  // m: {nx, ny, max, d: [density x major]}, or null (nothing received yet: transparent)
  apply(m) {
    if (m) {
      if (m.nx !== this.nx || m.ny !== this.ny || m.d.length !== this.nx * this.ny) {
        throw new Error(`heat frame ${m.nx} x ${m.ny} (${m.d.length} values) for a ${this.nx} x ${this.ny} grid`);
      }
      this.density.set(m.d);
      this.max = m.max; this.u = m.u;
    }
    const max = this.max > 0 ? this.max : 1;
    for (let i = 0; i < this.nx; i++) {
      for (let j = 0; j < this.ny; j++) heatColor(this.density[i * this.ny + j] / max, this.pixels, (j * this.nx + i) * 4);
    }
    this.texture.needsUpdate = true;
  }

  // density[i][j] like the Python reference (shape nx, ny)
  grid() {
    const out = [];
    for (let i = 0; i < this.nx; i++) out.push(Array.from(this.density.subarray(i * this.ny, (i + 1) * this.ny)));
    return out;
  }
}

// ---------------------------------------------------------------- secondary view (ch. 8.3.3)
// A circle in its own xy plane drawn as a flat band of triangles, width w about radius r
// (both m). Not fat lines (LineSegments2): a software renderer (SwiftShader) draws each of
// their instanced segments as a draw of its own, ~2.4 ms for a 96-segment ring a frame
// (hhrViewerState.profileDraw), while this band of 192 triangles costs ~0.1 ms.
class RingBand {
  constructor(color, n = 96) {
    this.n = n;
    this.pos = new Float32Array(n * 6);
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(this.pos, 3).setUsage(THREE.DynamicDrawUsage));
    const idx = [];
    for (let i = 0; i < n; i++) {
      const j = (i + 1) % n;
      idx.push(2 * i, 2 * i + 1, 2 * j, 2 * j, 2 * i + 1, 2 * j + 1);
    }
    g.setIndex(idx);
    // drawn on the work plane, where the task's lines and mesh also lie: pulled towards the
    // camera in depth so it wins over them there, still hidden by what is really in front
    this.mesh = new THREE.Mesh(g, new THREE.MeshBasicMaterial({ color, side: THREE.DoubleSide, polygonOffset: true,
      polygonOffsetFactor: -2, polygonOffsetUnits: -8 }));
    this.r = null; this.w = null;
    this.set(1, 0.01);
  }

  set(r, w) {   // rebuilt only when the radius or the width changes by more than a hair
    if (this.r !== null && Math.abs(r - this.r) <= 1e-6 && Math.abs(w - this.w) <= 0.02 * this.w) return;
    this.r = r; this.w = w;
    const a = Math.max(0, r - w / 2), b = r + w / 2;
    for (let i = 0; i < this.n; i++) {
      const t = (i / this.n) * Math.PI * 2, c = Math.cos(t), s = Math.sin(t);
      this.pos.set([a * c, a * s, 0, b * c, b * s, 0], i * 6);
    }
    const g = this.mesh.geometry;
    g.attributes.position.needsUpdate = true;
    g.computeBoundingBox();
    g.computeBoundingSphere();
  }
}

export class SecondaryView {
  constructor(scene) {
    const r = scene.robot, wp = scene.work_plane;
    this.R = r.reach_radius_m;
    this.centreBody = v3(r.reach_centre_body);
    this.toolAxisBody = r.tool_axis_body ? v3(r.tool_axis_body).normalize() : null;
    this.planeO = v3(wp.origin);
    this.planeN = v3(wp.x_axis).cross(v3(wp.y_axis)).normalize();
    this.planeQ = new THREE.Quaternion().setFromUnitVectors(new THREE.Vector3(0, 0, 1), this.planeN);
    this.object = new THREE.Group();
    this.object.name = 'secondary';
    const mat = (c, o) => new THREE.MeshBasicMaterial({ color: c, transparent: true, opacity: o, depthWrite: false });
    this.sphere = new THREE.Mesh(new THREE.SphereGeometry(this.R, 32, 16), mat(0x3070ff, 0.15));
    this.centre = new THREE.Mesh(new THREE.SphereGeometry(this.R * 0.12, 16, 8), mat(0xffffff, 0.5));
    // fat lines (pixels wide, LineMaterial) so the red/green circle reads at a glance
    const fat = (flat, color, widthPx) => {
      const g = new LineSegmentsGeometry();
      g.setPositions(flat);
      const m = new LineMaterial({ color, linewidth: widthPx, worldUnits: false });
      this.materials.push(m);
      return new LineSegments2(g, m);
    };
    this.materials = [];
    // the largest possible intersection 2 px wide, the actual one 4 px (widths set per frame
    // from the view: fitWidths)
    this.maxRing = new RingBand(0x3070ff);
    this.interRing = new RingBand(0xff0000);
    this.maxCircle = this.maxRing.mesh;
    this.interCircle = this.interRing.mesh;
    this.rInt = 0;
    for (const c of [this.maxCircle, this.interCircle]) c.quaternion.copy(this.planeQ);
    const s = this.R * 0.25;   // end-effector cross: three orthogonal bars
    this.cross = fat([-s, 0, 0, s, 0, 0, 0, -s, 0, 0, s, 0, 0, 0, -s, 0, 0, s], 0xffff00, 3);
    this.object.add(this.sphere, this.centre, this.maxCircle, this.interCircle, this.cross);
    for (const o of this.object.children) o.visible = false;
    this.state = { quality: null, r_int: null, dist: null, cross: null, color: null, foot: null };
  }

  setResolution(w, h) { for (const m of this.materials) m.resolution.set(w, h); }

  // The rings for the next frame (drawFrame calls this before each): 2 and 4 screen pixels wide
  // for a camera (perspective) and the view's height in CSS pixels, at the rings' distance from
  // it; with no camera (in a headset) 1.5 mm a pixel.
  fitWidths(camera, heightPx) {
    let mPerPx = 0.0015;
    if (camera && camera.isPerspectiveCamera && heightPx > 0) {
      const d = camera.getWorldPosition(_w1).distanceTo(this.maxCircle.getWorldPosition(_w2));
      mPerPx = (2 * d * Math.tan(THREE.MathUtils.degToRad(camera.fov) / 2)) / heightPx;
    }
    this.maxRing.set(this.R, 2 * mPerPx);
    this.interRing.set(Math.max(this.rInt, 1e-6), 4 * mPerPx);
  }

  setPose(p, q) {   // robot body pose (state2_t): p world, q w,x,y,z body -> world
    const quat = new THREE.Quaternion(q[1], q[2], q[3], q[0]);
    const c = this.centreBody.clone().applyQuaternion(quat).add(v3(p));
    this.sphere.position.copy(c); this.centre.position.copy(c);
    this.sphere.visible = this.centre.visible = true;
    const d = c.clone().sub(this.planeO).dot(this.planeN);           // signed distance to the plane
    const foot = c.clone().addScaledVector(this.planeN, -d);
    this.maxCircle.position.copy(foot);
    this.maxCircle.visible = true;
    const rInt = Math.abs(d) < this.R ? Math.sqrt(this.R * this.R - d * d) : 0;
    // well placed: the intersection as large as the sphere allows, tool square to the plane
    let q01 = rInt / this.R;
    if (this.toolAxisBody) q01 *= Math.abs(this.toolAxisBody.clone().applyQuaternion(quat).dot(this.planeN));
    this.interCircle.position.copy(foot);
    this.rInt = rInt;   // the ring itself is sized in fitWidths
    this.interCircle.visible = rInt > 0;
    const col = qualityColor(q01);
    this.interCircle.material.color.setRGB(col[0], col[1], col[2]);
    this.state.quality = q01; this.state.r_int = rInt; this.state.dist = d; this.state.color = col;
    this.state.foot = [foot.x, foot.y, foot.z];
    this.state.centre = [c.x, c.y, c.z];
  }

  setTip(p) {
    this.cross.position.copy(v3(p));
    this.cross.visible = true;
    this.state.cross = [...p];
  }
}

// ---------------------------------------------------------------- compliance trials (ch. 5.2)
export class TrialView {
  constructor(desc, view) {
    this.desc = desc; this.view = view;
    const s = v3(desc.start), e = v3(desc.end);
    this.start = s; this.dir = e.clone().sub(s); this.length = this.dir.length(); this.dir.normalize();
    this.speed = desc.speed_mps ?? 0.3;
    const up = v3(desc.up || [0, 0, 1]).normalize();
    const h = desc.height_m ?? 0.3;
    this.object = new THREE.Group();
    this.object.name = `trial:${view}`;
    this.bars = [];
    if (view === 'detailed') {
      // the plane to sweep: along the path, height h about it
      const a = s.clone().addScaledVector(up, -h / 2), b = e.clone().addScaledVector(up, -h / 2);
      const c = e.clone().addScaledVector(up, h / 2), d = s.clone().addScaledVector(up, h / 2);
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.BufferAttribute(new Float32Array([a, b, c, d].flatMap((p) => [p.x, p.y, p.z])), 3));
      g.setIndex([0, 1, 2, 0, 2, 3]);
      this.plane = new THREE.Mesh(g, new THREE.MeshBasicMaterial({ color: 0x40a0ff, transparent: true, opacity: 0.25,
        side: THREE.DoubleSide, depthWrite: false }));
      this.object.add(this.plane);
      const marker = (p, color) => {
        const m = new THREE.Mesh(new THREE.SphereGeometry(0.02, 16, 8), new THREE.MeshBasicMaterial({ color }));
        m.position.copy(v3(p));
        return m;
      };
      if (desc.press) { this.press = marker(desc.press, 0x00cc22); this.object.add(this.press); }
      if (desc.release) { this.release = marker(desc.release, 0xff2020); this.object.add(this.release); }
      // bars 0.1 m apart sliding along the path at the requested speed, like a conveyor
      this.spacing = 0.1;
      const nb = Math.floor(this.length / this.spacing + 1e-6) + 1;   // enough to fill the path at any offset
      const bg = new THREE.BoxGeometry(0.008, 0.008, h);
      bg.applyQuaternion(new THREE.Quaternion().setFromUnitVectors(new THREE.Vector3(0, 0, 1), up));
      for (let i = 0; i < nb; i++) {
        const bar = new THREE.Mesh(bg, new THREE.MeshBasicMaterial({ color: 0xffffff }));
        this.bars.push(bar); this.object.add(bar);
      }
    } else {
      // basic: direction only
      const mid = s.clone().addScaledVector(this.dir, this.length / 2);
      this.arrow = new THREE.ArrowHelper(this.dir, mid.addScaledVector(this.dir, -0.1), 0.2, 0x40a0ff, 0.06, 0.04);
      this.object.add(this.arrow);
    }
    this.t0 = null;
  }

  // t_s: seconds since the trial started (bus time)
  update(t_s) {
    if (!this.bars.length) return;
    const offset = ((t_s * this.speed) % this.spacing + this.spacing) % this.spacing;
    this.bars.forEach((b, i) => {
      const s = offset + i * this.spacing;
      b.position.copy(this.start).addScaledVector(this.dir, Math.min(s, this.length));
      b.visible = s <= this.length;
    });
    this.barOffset = offset;
    this.barTime = t_s;
  }
}
