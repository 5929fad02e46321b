// The hhr AR view: the task state in the mocap world, for a laptop browser or a WebXR headset.
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { ARButton } from 'three/examples/jsm/webxr/ARButton.js';
import { decodePaint, PROTOCOL_VERSION } from './protocol.js';
import { PaintView, LinesView, HeatmapView, SecondaryView, TrialView } from './views.js';
import { Panel } from './panel.js';
import { FormView } from './form.js';

THREE.ColorManagement.enabled = false;   // colours are screen values (see outputColorSpace)
const params = new URLSearchParams(location.search);
const token = params.get('token') || '';
const nowMs = () => performance.timeOrigin + performance.now();   // epoch ms, sub-ms resolution

// ------------------------------------------------------------------ renderer and world
const view = document.getElementById('view');
// Antialiasing: on with a GPU; off on a software renderer (SwiftShader, llvmpipe),
// where multisampling costs more than the whole scene (make bench-viewer: 10 vs 22 fps).
// ?aa=1 / ?aa=0 force it.
function softwareRenderer() {
  try {
    const gl = document.createElement('canvas').getContext('webgl2');
    const ext = gl && gl.getExtension('WEBGL_debug_renderer_info');
    const name = ext ? gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : '';
    gl?.getExtension('WEBGL_lose_context')?.loseContext();
    return /swiftshader|llvmpipe|software/i.test(name);
  } catch (e) { return false; }
}
const software = softwareRenderer();
const antialias = params.has('aa') ? params.get('aa') !== '0' : !software;
// Layered drawing (drawLayered) on a software renderer; a GPU draws the whole scene in
// well under a millisecond and needs none. ?layers=0|1 forces.
const layered = params.has('layers') ? params.get('layers') !== '0' : software;
// Presenting on a software renderer (?present=readback|canvas). Without GPU compositing
// the browser reads a WebGL canvas back at every commit, on the page's main thread, which
// waits there until the renderer has finished the frame (make bench-viewer --trace:
// Commit -> GLES2::ReadPixels was two thirds of the main thread) and messages wait behind
// it. So the frame is drawn into a render target instead, only the rectangle that changed
// is read back asynchronously (a pixel buffer and a fence: renderer.readRenderTargetPixelsAsync)
// and put into a plain 2D canvas, which is what the page shows. The main thread never waits
// for the renderer. With a GPU (and in WebXR) the WebGL canvas is shown as usual.
let readback = layered && params.get('present') !== 'canvas';   // false from presentOnCanvas() on
// An opaque canvas (the scene has a background; WebXR gives its own layer with alpha for
// passthrough), so the compositor need not blend it; one pixel per CSS pixel on a
// software renderer, at most two on a GPU.
const opaqueCanvas = params.get('alpha') !== '1';
const renderer = new THREE.WebGLRenderer({ antialias, alpha: !opaqueCanvas, powerPreference: 'high-performance',
  preserveDrawingBuffer: layered });   // layered on the canvas: it keeps the last frame
renderer.setPixelRatio(software ? 1 : Math.min(2, window.devicePixelRatio || 1));
renderer.xr.enabled = !readback;
// The colour schemes are screen colours (ch. 7.2.1's blue/green/red): write them
// unconverted, so a pixel shows exactly what colors.js says.
renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
// what the page shows: the WebGL canvas, or the 2D canvas the readbacks are put into. The
// readback rows come bottom up, so that canvas is shown flipped (a CSS transform, free).
let display = readback ? document.createElement('canvas') : renderer.domElement;
let display2d = readback ? display.getContext('2d', { alpha: false }) : null;
if (readback) display.style.transform = 'scaleY(-1)';
view.appendChild(display);
const scene3 = new THREE.Scene();
scene3.background = new THREE.Color(0x202428);
const camera = new THREE.PerspectiveCamera(50, 1, 0.01, 50);
const controls = new OrbitControls(camera, display);

// Three.js is y up; mocap is z up. Without an alignment the mocap world is shown
// rotated so z is up on screen; with one, root = T_headsetworld_mocap (the inverse of
// alignment2_t's T_mocap_headsetworld), so in a headset the content sits on the real objects.
const Z_UP = new THREE.Matrix4().makeRotationX(-Math.PI / 2);
const root = new THREE.Group();
root.matrixAutoUpdate = false;
root.matrix.copy(Z_UP);
scene3.add(root);
const grid = new THREE.GridHelper(2, 20, 0x555555, 0x383838);
grid.rotation.x = Math.PI / 2;   // the floor z = 0 in mocap coordinates
root.add(grid);
const robotAxes = new THREE.AxesHelper(0.08);
const truthAxes = new THREE.AxesHelper(0.05);
truthAxes.material.transparent = true; truthAxes.material.opacity = 0.4;
const eeMarker = new THREE.Mesh(new THREE.SphereGeometry(0.006, 12, 6), new THREE.MeshBasicMaterial({ color: 0xff00ff }));
for (const o of [robotAxes, truthAxes, eeMarker]) { o.visible = false; root.add(o); }

// Two layers: what moves with the 100 Hz poses (the robot's axes, the target dot, the
// secondary view, a running trial view) is DYNAMIC; the rest (the spray target mesh,
// the lines, the heatmap, the floor grid) changes only with its own messages or the
// camera. On a software renderer a 20k-face mesh costs ~11 ms a frame to rasterise
// (profileDraw) and poses arrive ten times as often as paint states, so the static
// layer is drawn only when it changes (drawLayered) and most frames redraw only where
// the dynamic objects are. ?layers=0 draws everything every frame.
const STATIC = 0, DYNAMIC = 1;
// Drawn layered, dynamic objects test against the static layer's depth but never write
// it, so the canvas's depth buffer always holds the static layer's and a frame need
// only restore colour where they were.
const dynamicLayer = (o) => {
  o.traverse((c) => {
    c.layers.set(DYNAMIC);
    if (layered && c.material) for (const m of [c.material].flat()) m.depthWrite = false;
  });
  return o;
};
for (const o of [robotAxes, truthAxes, eeMarker]) dynamicLayer(o);
let staticDirty = true;        // the static layer must be drawn again: where staticDamage says,
const staticDamage = new Set(); // the objects that changed (their screen rectangles), or all of it
let staticAll = true;           // (the camera, the alignment, the view switched, the canvas resized)
// a static object changed (e.g. a paint state): only where it is drawn; none given: everything
const markStatic = (o) => { staticDirty = true; if (o) staticDamage.add(o); else staticAll = true; return true; };

// ------------------------------------------------------------------ state
const S = {
  connected: false, control: false, hello: null, sceneLoaded: false, sceneError: null,
  counts: {}, lastId: {}, errors: [], unknownLines: 0, frames: 0, renders: 0, fps: 0,
  dataFrames: 0, acked: 0, staticDraws: 0, timing: {},   // ms per kind: main thread, but readback_wait
    // data frames applied / acknowledged to the server (its flow control)
  drawingView: params.get('view') === 'heatmap' ? 'heatmap' : 'lines',
  trial: null, trialView: null, alignment: null, rates: {}, status: new Map(),
  busU: null, busAtMs: null, joints: null,
  applied: [],            // ring of {ch, id, u, recv, frame} (ms epoch): what was drawn when
  pendingApplied: [],     // applied, not drawn yet
  inFlight: [],           // drawn, being read back to be shown (readback)
};
const APPLIED_MAX = 5000;
let appliedTotal = 0;   // entries ever logged (S.applied keeps the newest APPLIED_MAX or so)
function logApplied(a) {
  S.applied.push(a);
  appliedTotal++;
  if (S.applied.length > APPLIED_MAX + 500) S.applied.splice(0, S.applied.length - APPLIED_MAX);
}
let dirty = true;   // something changed since the last rendered frame
let sceneDef = null, paintViews = new Map(), linesView = null, heatmapView = null, secondary = null, trialView = null;
let lastTip = null;

function setDrawingView(v) {
  S.drawingView = v;
  if (linesView) linesView.object.visible = v === 'lines';
  if (heatmapView) heatmapView.object.visible = v === 'heatmap';
  panel.setDrawingView(v);
  markStatic();
  requestDraw();
}

async function loadScene() {
  const r = await fetch('/api/scene');
  if (r.status === 404) { panel.setRigKind('none'); return; }
  if (!r.ok) throw new Error(`/api/scene: HTTP ${r.status}`);
  sceneDef = await r.json();
  for (const m of sceneDef.meshes || []) {
    const pv = new PaintView(m);
    paintViews.set(m.id, pv);
    root.add(pv.object);
  }
  if ((sceneDef.lines || []).length) {
    linesView = new LinesView(sceneDef.lines);
    root.add(linesView.object);
  }
  // the grid comes with the scene (hhr-viewer derives one when the scene file has none)
  if (sceneDef.heatmap && sceneDef.work_plane && (sceneDef.lines || []).length) {
    heatmapView = new HeatmapView(sceneDef);
    root.add(heatmapView.object);
  }
  if (sceneDef.robot && sceneDef.work_plane) {
    secondary = new SecondaryView(sceneDef);
    root.add(dynamicLayer(secondary.object));
  }
  S.sceneLoaded = true;
  panel.setRigKind(linesView ? 'drawing' : sceneDef.trials ? 'compliance' : paintViews.size ? 'spray' : 'none');
  setDrawingView(S.drawingView);
  fit();
  resize();
}

function fit() {
  root.updateMatrixWorld(true);
  const box = new THREE.Box3();
  const visible = (o) => { for (let x = o; x && x !== root; x = x.parent) if (!x.visible) return false; return true; };
  root.traverse((o) => {
    if (o === grid || o === root || !o.geometry || !visible(o)) return;
    if (!o.geometry.boundingBox) o.geometry.computeBoundingBox();
    box.union(o.geometry.boundingBox.clone().applyMatrix4(o.matrixWorld));
  });
  if (box.isEmpty()) box.setFromCenterAndSize(new THREE.Vector3(0, 1, 0), new THREE.Vector3(1, 1, 1));
  const c = box.getCenter(new THREE.Vector3()), size = box.getSize(new THREE.Vector3()).length();
  // look along mocap +x (where a person holding the robot looks), from behind and a little above
  const fwd = new THREE.Vector3(1, 0, 0).applyMatrix4(new THREE.Matrix4().extractRotation(root.matrix));
  const up = new THREE.Vector3(0, 0, 1).applyMatrix4(new THREE.Matrix4().extractRotation(root.matrix));
  camera.up.copy(up);
  camera.position.copy(c).addScaledVector(fwd, -1.1 * size).addScaledVector(up, 0.25 * size);
  controls.target.copy(c);
  controls.update();
  requestDraw();
}

// ------------------------------------------------------------------ messages
function busTime() {   // bus time now, s, extrapolated from the newest message by the browser clock
  if (S.busU === null) return null;
  return S.busU / 1e6 + (nowMs() - S.busAtMs) / 1000;
}

function poseOf(m) { return [m.p, m.q]; }

const handlers = {
  state(m) {
    const [p, q] = poseOf(m);
    if (p.includes(null) || q.includes(null)) return;
    const axes = m.ch === 'TRUTH_ROBOT' ? truthAxes : robotAxes;
    axes.position.set(p[0], p[1], p[2]);
    axes.quaternion.set(q[1], q[2], q[3], q[0]);
    axes.visible = true;
    // the estimate drives the secondary view; the truth only when there is no estimator
    if (secondary && (m.ch === 'STATE_ROBOT' || !S.lastId.STATE_ROBOT)) secondary.setPose(p, q);
  },
  body(m) {
    if (m.ch === 'TRUTH_TIP' && !m.p.includes(null)) { lastTip = m.p; if (secondary) { secondary.setTip(m.p); return true; } }
    return false;
  },
  ee(m) {
    if (m.p.includes(null)) return;
    eeMarker.position.set(m.p[0], m.p[1], m.p[2]);
    eeMarker.visible = true;
    if (secondary && !lastTip) secondary.setTip(m.p);   // no tip truth: show where the planner wants it
  },
  joints(m) { S.joints = { reachable: m.r, clamp: m.c, status: m.s, n: m.a.length }; panel.setJoints(S.joints); return false; },
  line(m) {
    if (!linesView || !linesView.apply(m)) { S.unknownLines++; return false; }
    panel.setLines(m.nd, m.n);
    return markStatic(linesView.object);
  },
  heat(m) { if (!heatmapView) return false; heatmapView.apply(m); return heatmapView.object.visible && markStatic(heatmapView.object); },
  form(m) { forms.apply(m); return false; },   // a DOM overlay, not the 3D scene
  paint(m) {
    const pv = paintViews.get(m.mesh) || (paintViews.size === 1 ? [...paintViews.values()][0] : null);
    if (!pv) { S.errors.push(`paint state for unknown mesh ${m.mesh}`); return; }
    panel.setPaint(m);
    return pv.apply(m) && markStatic(pv.object);   // false: no face changed colour
  },
  align(m) {
    S.alignment = { status: m.s, p: m.p, q: m.q, rp: m.rp, rr: m.rr, n: m.n, u: m.u };
    if (m.s >= 1 && !m.p.includes(null)) {
      const T = new THREE.Matrix4().compose(new THREE.Vector3(...m.p), new THREE.Quaternion(m.q[1], m.q[2], m.q[3], m.q[0]),
        new THREE.Vector3(1, 1, 1));
      root.matrix.copy(T.invert());
    } else {
      root.matrix.copy(Z_UP);
    }
    root.matrixWorldNeedsUpdate = true;
    panel.setAlignment(S.alignment);
    return markStatic();
  },
  trial(m) {
    S.trial = m;
    if (trialView) { root.remove(trialView.object); trialView = null; }
    S.trialView = null;
    const cond = Object.fromEntries((m.condition || '').split(',').filter((kv) => kv.includes('='))
      .map((kv) => kv.split('=').map((s) => s.trim())));
    if (cond.view === 'heatmap' || cond.view === 'lines') setDrawingView(cond.view);
    if (m.event === 1) {   // EVENT_START
      const desc = sceneDef?.trials?.[m.task];
      if (desc) {
        const v = cond.view === 'basic' || cond.view === 'detailed' ? cond.view : (desc.view || 'detailed');
        trialView = new TrialView(desc, v);
        trialView.t0 = m.u / 1e6;
        root.add(dynamicLayer(trialView.object));
        S.trialView = v;
      }
    }
    panel.setTrial(m, S.trialView);
  },
  status(m) {
    S.status.set(`${m.host}/${m.proc}/${m.rep}`, m);
    panel.setStatus(S.status);
    return false;
  },
};

function time(kind, ms) {
  const tm = S.timing[kind] || (S.timing[kind] = { n: 0, ms: 0 });
  tm.n++; tm.ms += ms;
}

function onFrame(m) {
  const h = handlers[m.t];
  if (h) {
    const t0 = performance.now();
    const changed = h(m) !== false;   // handlers say false when nothing in the 3D scene changed
    time(m.t, performance.now() - t0);
    S.counts[m.t] = (S.counts[m.t] || 0) + 1;
    S.lastId[m.ch] = m.id;
    // bus time: the newest utime; a trial event resets it (a replay or a restarted sim goes back in time)
    if (m.t !== 'status' && typeof m.u === 'number' && (S.busU === null || m.u >= S.busU || m.t === 'trial')) {
      S.busU = m.u; S.busAtMs = nowMs();
    }
    const rec = { ch: m.ch, id: m.id, u: m.u, recv: nowMs(), frame: null };
    if (changed) { S.pendingApplied.push(rec); requestDraw(); } else { rec.frame = rec.recv; logApplied(rec); }
    S.dataFrames++;
    return;
  }
  switch (m.t) {
    case 'hello':
      if (m.version !== PROTOCOL_VERSION) S.errors.push(`server protocol ${m.version}, page ${PROTOCOL_VERSION}`);
      S.hello = m; S.control = m.control; panel.setControl(m.control); forms.setControl(m.control);
      break;
    case 'rates': S.rates = m.hz; panel.setRates(m.hz, m.clients); break;
    case 'ok': panel.say(`ok (${m.ref ?? ''})`); if (m.fid !== undefined) forms.answered(m.fid); break;
    case 'error':
      if (m.fid !== undefined) { forms.refused(m.fid, m.error); break; }   // a form answer the server refused
      S.errors.push(m.error); panel.say(`error: ${m.error}`); break;
    default: S.errors.push(`unknown frame ${m.t}`);
  }
}

let ws = null;
function connect() {
  const url = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws${token ? `?token=${encodeURIComponent(token)}` : ''}`;
  ws = new WebSocket(url);
  ws.binaryType = 'arraybuffer';
  ws.onopen = () => { S.connected = true; S.dataFrames = 0; S.acked = 0; panel.setConnected(true); };
  ws.onclose = () => { S.connected = false; panel.setConnected(false); setTimeout(connect, 1000); };
  ws.onmessage = (ev) => {
    try {
      onFrame(typeof ev.data === 'string' ? JSON.parse(ev.data) : decodePaint(ev.data));
    } catch (e) {
      S.errors.push(String(e));
      if (S.errors.length > 100) S.errors.shift();
    }
    // Tell the server what has been applied, as soon as it is: it sends at most a small
    // window beyond, and keeps only the newest of the rest, so a slow page skips
    // instead of lagging (frames would otherwise queue inside the browser). Acking
    // here, not after the next rendered frame, keeps a message from waiting at the
    // server for a frame the page is still drawing.
    if (!ackOnFrame) sendAck();
  };
}

// ?ack=frame acknowledges after each drawn frame instead (the old way, for comparison)
const ackOnFrame = params.get('ack') === 'frame';
function sendAck() {
  if (S.dataFrames !== S.acked && ws && ws.readyState === WebSocket.OPEN) {
    ws.send(`{"t":"ack","n":${S.dataFrames}}`);
    S.acked = S.dataFrames;
  }
}

function sendControl(req) {
  if (!ws || ws.readyState !== WebSocket.OPEN) return false;
  ws.send(JSON.stringify({ t: 'trial', ref: Date.now(), ...req }));
  return true;
}

// ------------------------------------------------------------------ panel, resize, loop
const panel = new Panel(document.getElementById('panel'), { setDrawingView, sendControl, fit });
const forms = new FormView(document.body, (msg) => {
  if (!ws || ws.readyState !== WebSocket.OPEN) return false;
  ws.send(JSON.stringify(msg));
  return true;
});

function resize() {
  const w = view.clientWidth || 1, h = view.clientHeight || 1;
  lastRect = null;
  renderer.setSize(w, h, false);
  if (readback) {   // (setting a canvas's size clears it, even to the same size: then all of it again)
    const b = renderer.getDrawingBufferSize(drawSize);
    if (display.width !== b.x || display.height !== b.y) { display.width = b.x; display.height = b.y; markStatic(); }
  }
  display.style.width = `${w}px`;
  display.style.height = `${h}px`;
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
  if (linesView) linesView.setResolution(w, h);
  if (secondary) secondary.setResolution(w, h);
  requestDraw();
}
window.addEventListener('resize', resize);

// Render on demand: a frame only when something changed (a message, the camera, a
// moving trial view) or in a headset, so an idle operator page costs nothing on the
// rig's machine; at most one frame per animation frame (a second one before the
// browser has taken the first would never be seen).
//
// Where: in a task of its own right after the change, not in requestAnimationFrame
// (?loop=raf draws there, for comparison). Without GPU compositing (a software
// renderer, e.g. headless chromium with --disable-gpu) the browser reads every WebGL
// frame back when it commits the next one, in BeginMainFrame just after the rAF
// callbacks, and the main thread waits there until the GPU process has finished
// drawing (make bench-viewer --trace: GLES2::ReadPixels under Commit was ~70 % of the
// main thread). Drawn in a task, the frame is rasterised while the main thread handles
// messages, and the commit only copies it.
const loopMode = params.get('loop') === 'raf' ? 'raf' : 'task';
const markDirty = () => requestDraw();
controls.addEventListener('change', markDirty);
let fpsCount = 0, fpsT0 = performance.now();
let rafPending = false, taskPending = false, drawnThisFrame = false;
const chan = new MessageChannel();
chan.port1.onmessage = () => { taskPending = false; if (dirty && !drawnThisFrame) drawFrame(); };

function requestDraw() {
  dirty = true;
  if (renderer.xr.isPresenting) return;                // the XR loop draws every XR frame
  if (loopMode === 'task' && !drawnThisFrame && !taskPending) { taskPending = true; chan.port2.postMessage(0); }
  if (!rafPending) { rafPending = true; requestAnimationFrame(onAnimationFrame); }
}

let staticTex = null;   // the static layer's colour as last drawn, to restore where dynamic objects were
const staticView = { cam: new THREE.Matrix4(), proj: new THREE.Matrix4(), root: new THREE.Matrix4() };
const drawSize = new THREE.Vector2();

function staticChanged() {   // the camera or the world's placement moved since the static layer was drawn
  camera.updateMatrixWorld();
  root.updateMatrixWorld();
  return !staticView.cam.equals(camera.matrixWorld) || !staticView.proj.equals(camera.projectionMatrix) ||
    !staticView.root.equals(root.matrixWorld);
}

// the kept static layer back onto the canvas (scissored to where the dynamic objects were)
const compMat = new THREE.ShaderMaterial({
  glslVersion: THREE.GLSL3,
  uniforms: { tColor: { value: null } },
  vertexShader: 'out vec2 vUv; void main() { vUv = uv; gl_Position = vec4(position.xy, 0.0, 1.0); }',
  fragmentShader: 'precision highp float; uniform sampler2D tColor; in vec2 vUv;\n' +
    'out vec4 outColor;\n' +
    'void main() { outColor = texture(tColor, vUv); }',
  depthTest: false, depthWrite: false,
});
const compQuad = new THREE.Mesh(new THREE.PlaneGeometry(2, 2), compMat);
compQuad.frustumCulled = false;
const compScene = new THREE.Scene();
compScene.add(compQuad);
const compCam = new THREE.OrthographicCamera(-1, 1, 1, -1, 0, 1);

// Where on the canvas (drawing-buffer pixels, [x0, y0, x1, y1], y up) objects are drawn;
// null: anywhere (something straddles the camera plane).
const _box = new THREE.Box3(), _v = new THREE.Vector3();
function screenRect(objects, w, h) {
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  const visit = (o) => {
    if (!o.visible) return true;
    if (o.geometry) {
      if (!o.geometry.boundingBox) o.geometry.computeBoundingBox();
      _box.copy(o.geometry.boundingBox).applyMatrix4(o.matrixWorld);
      for (let k = 0; k < 8; k++) {
        _v.set(k & 1 ? _box.max.x : _box.min.x, k & 2 ? _box.max.y : _box.min.y, k & 4 ? _box.max.z : _box.min.z);
        _v.applyMatrix4(camera.matrixWorldInverse);
        if (_v.z > -camera.near) return false;            // at or behind the camera: no rectangle
        _v.applyMatrix4(camera.projectionMatrix);
        const x = (_v.x + 1) / 2 * w, y = (_v.y + 1) / 2 * h;
        x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
      }
    }
    for (const c of o.children) if (!visit(c)) return false;
    return true;
  };
  for (const o of objects) if (!visit(o)) return null;
  if (x0 > x1) return [0, 0, 0, 0];
  const m = 6;   // fat lines are drawn up to 4 px wide about their geometry
  return [Math.max(0, Math.floor(x0) - m), Math.max(0, Math.floor(y0) - m), Math.min(w, Math.ceil(x1) + m),
          Math.min(h, Math.ceil(y1) + m)];
}
const dynamicRect = (w, h) => screenRect(root.children.filter((o) => o.layers.mask & (1 << DYNAMIC)), w, h);
const emptyRect = (q) => q[2] <= q[0] || q[3] <= q[1];
function unionRect(a, b) {   // null (everywhere) wins; an empty one adds nothing
  if (!a || !b) return null;
  if (emptyRect(a)) return b;
  if (emptyRect(b)) return a;
  return [Math.min(a[0], b[0]), Math.min(a[1], b[1]), Math.max(a[2], b[2]), Math.max(a[3], b[3])];
}
let lastRect = null;        // where the dynamic objects were drawn last frame (null: the whole canvas)

// A layered frame, drawn into frameRT (readback) or onto the canvas. When the static layer
// changed (a paint state, line progress, the camera, the alignment) it is drawn whole
// (colour and depth) and its colour copied into staticTex; otherwise the target still
// holds the last frame and only the rectangle where the dynamic objects were or are now
// is restored from staticTex. Then the dynamic objects are drawn over it. Returns the
// rectangle that changed ([x0, y0, x1, y1] drawing-buffer pixels, y up).
let frameRT = null;
const _region = new THREE.Box2(), _at = new THREE.Vector2();
function drawLayered() {
  renderer.getDrawingBufferSize(drawSize);
  const w = drawSize.x, h = drawSize.y;
  if (!staticTex || staticTex.image.width !== w || staticTex.image.height !== h) {
    if (staticTex) staticTex.dispose();
    staticTex = new THREE.FramebufferTexture(w, h);
    // copyTexSubImage2D needs the target's own format: RGB8 for the opaque canvas
    const rgb = !readback && opaqueCanvas;
    staticTex.format = rgb ? THREE.RGBFormat : THREE.RGBAFormat;
    staticTex.internalFormat = rgb ? 'RGB8' : 'RGBA8';
    compMat.uniforms.tColor.value = staticTex;
    staticAll = true;
    if (readback) {
      if (frameRT) frameRT.dispose();
      frameRT = new THREE.WebGLRenderTarget(w, h, { depthBuffer: true, minFilter: THREE.NearestFilter,
        magFilter: THREE.NearestFilter });
    }
    staticDirty = true;
  }
  renderer.setRenderTarget(readback ? frameRT : null);
  const moved = staticChanged();
  root.updateMatrixWorld();
  const now = dynamicRect(w, h);
  const all = [0, 0, w, h];
  // what changes this frame: where the dynamic objects were and are, and where static ones changed
  const redraw = staticDirty || moved;
  let r = unionRect(lastRect, now);
  if (redraw) {
    if (staticAll || moved || !readback) {
      r = all;   // (on the canvas the static layer is kept whole: copyFramebufferToTexture copies all of it)
    } else {
      for (const o of staticDamage) r = unionRect(r, screenRect([o], w, h));
    }
  } else if (r && emptyRect(r)) {
    lastRect = now; S.rectPx = 0; renderer.setRenderTarget(null); return r;   // nothing visible moved
  }
  r = r || all;
  const pr = renderer.getPixelRatio();
  renderer.setScissor(r[0] / pr, r[1] / pr, (r[2] - r[0]) / pr, (r[3] - r[1]) / pr);
  renderer.setScissorTest(true);
  if (redraw) {
    // the static layer again where it changed (the clear is scissored too), and kept there
    camera.layers.set(STATIC);
    renderer.render(scene3, camera);
    if (readback) {
      _region.min.set(r[0], r[1]); _region.max.set(r[2], r[3]);
      renderer.copyTextureToTexture(frameRT.texture, staticTex, _region, _at.set(r[0], r[1]));
      renderer.setRenderTarget(frameRT);   // the copy leaves the canvas's framebuffer bound
    } else {
      renderer.copyFramebufferToTexture(staticTex);
    }
    staticView.cam.copy(camera.matrixWorld); staticView.proj.copy(camera.projectionMatrix);
    staticView.root.copy(root.matrixWorld);
    staticDirty = false; staticAll = false; staticDamage.clear();
    S.staticDraws++;
  } else {
    // the kept static layer back where the dynamic objects were and are
    renderer.autoClear = false;
    renderer.render(compScene, compCam);
    renderer.autoClear = true;
  }
  S.rectPx = (r[2] - r[0]) * (r[3] - r[1]);
  lastRect = now;
  camera.layers.set(DYNAMIC);
  const bg = scene3.background;
  scene3.background = null;
  renderer.autoClear = false;
  renderer.render(scene3, camera);
  renderer.autoClear = true;
  scene3.background = bg;
  camera.layers.enableAll();
  renderer.setScissorTest(false);
  renderer.setRenderTarget(null);
  return r;
}

// The readback in flight (at most one; the next frame is drawn when it has been shown), with
// the messages the frame shows.
let presenting = null;
async function present(r, shows) {
  const w = r[2] - r[0], h = r[3] - r[1];
  if (w > 0 && h > 0) {
    const px = new Uint8ClampedArray(w * h * 4);
    const t0 = performance.now();
    await renderer.readRenderTargetPixelsAsync(frameRT, r[0], r[1], w, h, px);
    const t1 = performance.now();
    if (display2d) display2d.putImageData(new ImageData(px, w, h), r[0], r[1]);   // rows bottom up: the canvas is shown flipped
    time('readback_wait', t1 - t0);   // drawn and read back: wall time, the renderer's (the main thread is free)
    time('put', performance.now() - t1);
  }
  frameShown(shows);
}

function frameShown(shows) {
  const now = nowMs();
  for (const a of shows) { a.frame = now; logApplied(a); }
  S.renders++;
  fpsCount++;
  if (ackOnFrame) sendAck();
}

function drawFrame() {
  if (presenting) return;   // drawn when the frame being read back has been shown (dirty stays set)
  dirty = false;
  const t0 = performance.now();
  if (secondary) secondary.fitWidths(renderer.xr.isPresenting ? null : camera, view.clientHeight);
  let rect = null;
  if (layered && !renderer.xr.isPresenting) {
    rect = drawLayered();
  } else {
    camera.layers.enableAll();
    renderer.render(scene3, camera);
  }
  time('render', performance.now() - t0);
  drawnThisFrame = true;
  const shows = S.pendingApplied.splice(0);
  if (!readback) { frameShown(shows); return; }
  S.inFlight = shows;
  presenting = present(rect, shows).catch((e) => { S.errors.push(`readback: ${e}`); })
    .finally(() => {
      presenting = null;
      S.inFlight = [];
      if (dirty) requestDraw();
    });
}

function tickFps() {
  const el = performance.now() - fpsT0;
  if (el >= 1000) { S.fps = (fpsCount * 1000) / el; fpsCount = 0; fpsT0 = performance.now(); panel.setFps(S.fps); }
}

function onAnimationFrame() {
  rafPending = false;
  if (renderer.xr.isPresenting) return;
  S.frames++;
  drawnThisFrame = false;                               // a new frame: one more draw allowed
  const t = busTime();
  if (trialView && t !== null && trialView.t0 !== null) { trialView.update(t - trialView.t0); dirty = true; }
  controls.update();
  if (dirty) {
    if (loopMode === 'raf') drawFrame();
    else if (!taskPending) { taskPending = true; chan.port2.postMessage(0); }   // right after this frame's commit
  }
  tickFps();
  // keep the frames coming while something moves; an idle page asks for none
  if (dirty || trialView) { rafPending = true; requestAnimationFrame(onAnimationFrame); }
}

// in a headset the XR session gives the frames: draw each (the head moves)
renderer.xr.addEventListener('sessionstart', () => renderer.setAnimationLoop(() => {
  S.frames++;
  const t = busTime();
  if (trialView && t !== null && trialView.t0 !== null) trialView.update(t - trialView.t0);
  drawFrame();
  tickFps();
}));
renderer.xr.addEventListener('sessionend', () => { renderer.setAnimationLoop(null); requestDraw(); });

// WebXR needs the WebGL canvas itself: a page presenting through readbacks switches to it
function presentOnCanvas() {
  if (!readback) return;
  readback = false;
  display.replaceWith(renderer.domElement);
  display = renderer.domElement;
  display2d = null;
  controls.disconnect();
  controls.connect(display);
  renderer.xr.enabled = true;
  if (staticTex) { staticTex.dispose(); staticTex = null; }   // made again in the canvas's format
  resize();
}

// WebXR: the AR button only where the browser offers immersive-ar (Quest browser, HoloLens 2 Edge)
if (navigator.xr && navigator.xr.isSessionSupported) {
  navigator.xr.isSessionSupported('immersive-ar').then((ok) => {
    if (!ok) return;
    presentOnCanvas();
    document.body.appendChild(ARButton.createButton(renderer, {
      optionalFeatures: ['local-floor', 'dom-overlay'], domOverlay: { root: document.getElementById('panel') } }));
    renderer.xr.addEventListener('sessionstart', () => { scene3.background = null; grid.visible = false; });
    renderer.xr.addEventListener('sessionend', () => { scene3.background = new THREE.Color(0x202428); grid.visible = true; });
  }).catch(() => {});
}

// ------------------------------------------------------------------ read-only debug view for tests and benches
function copy(x) { return x === null || x === undefined ? x : JSON.parse(JSON.stringify(x)); }
window.hhrViewerState = Object.freeze({
  get connected() { return S.connected; },
  get control() { return S.control; },
  get sceneLoaded() { return S.sceneLoaded; },
  get sceneError() { return S.sceneError; },
  get counts() { return { ...S.counts }; },
  get lastId() { return { ...S.lastId }; },
  get errors() { return [...S.errors]; },
  get unknownLines() { return S.unknownLines; },
  get frames() { return S.frames; },          // animation-loop ticks
  get renders() { return S.renders; },        // frames actually drawn
  get staticDraws() { return S.staticDraws; }, // of them, frames that drew the static layer again
  get rectPx() { return S.rectPx; },           // pixels the last layered frame drew
  get layered() { return layered; },
  get pending() { return S.pendingApplied.length + S.inFlight.length; },   // applied, not on screen yet
  get drawPending() { return dirty || presenting !== null; },   // something changed that is not shown yet
  get readback() { return readback; },         // shown through an asynchronous readback (software renderer)
  get fps() { return S.fps; },
  get antialias() { return antialias; },
  // mean main-thread ms per applied message kind and per render, since the page loaded
  get timing() { return Object.fromEntries(Object.entries(S.timing).map(([k, v]) => [k, { n: v.n, mean_ms: v.n ? v.ms / v.n : 0 }])); },
  get drawingView() { return S.drawingView; },
  get trial() { return copy(S.trial); },
  get trialView() { return S.trialView; },
  get trialBars() {
    return trialView ? { offset: trialView.barOffset ?? null, t: trialView.barTime ?? null, n: trialView.bars.length,
                         visible: trialView.bars.filter((b) => b.visible).length, speed: trialView.speed } : null;
  },
  get alignment() { return copy(S.alignment); },
  get rootMatrix() { return [...root.matrix.elements]; },
  get rates() { return { ...S.rates }; },
  get processes() { return [...S.status.values()].map((m) => ({ proc: m.proc, state: m.state, host: m.host, rep: m.rep })); },
  get lines() { return linesView ? linesView.snapshot() : []; },
  get paint() { return [...paintViews.values()].map((p) => copy(p.state)); },
  get heatmap() {
    return heatmapView ? { nx: heatmapView.nx, ny: heatmapView.ny, max: heatmapView.max, u: heatmapView.u, density: heatmapView.grid(),
                           grid: copy(sceneDef.heatmap) } : null;
  },
  get secondary() { return secondary ? copy(secondary.state) : null; },
  get joints() { return copy(S.joints); },
  get form() { return forms.state; },          // the open questionnaire form, or null
  // face colour (r, g, b in 0..1) of a paint mesh
  faceColor(mesh, i) { const p = paintViews.get(mesh); return p ? [...p.faceRgb.slice(i * 3, i * 3 + 3)] : null; },
  // applied messages since index k: [{ch, id, u, recv, frame}] (ms epoch)
  appliedSince(k) { return S.applied.slice(Math.max(0, k - (appliedTotal - S.applied.length))).map((a) => ({ ...a })); },
  get appliedCount() { return appliedTotal; },
  // For the bench: ms per frame drawn and finished (a 1-pixel readback waits for the GPU),
  // with everything, then with each of the views hidden in turn: what each view costs.
  profileDraw(n = 30) {
    const gl = renderer.getContext(), px = new Uint8Array(4);
    const time = (draw = () => renderer.render(scene3, camera)) => {   // the first quartile of n frames
      draw(); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
      const ts = [];
      for (let i = 0; i < n; i++) {
        const t0 = performance.now();
        draw(); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
        ts.push(performance.now() - t0);
      }
      ts.sort((a, b) => a - b);
      return ts[Math.floor(n / 4)];
    };
    camera.layers.enableAll();
    const out = { all: time() };
    for (const o of root.children) {
      if (!o.visible) continue;
      o.visible = false;
      out[`without ${o.name || o.type}`] = time();
      o.visible = true;
    }
    // each view alone, and each part of a view made of parts alone: what it costs over nothing
    const shown = [];
    root.traverse((o) => { if (o !== root && o.visible) shown.push(o); });
    const hideAll = () => shown.forEach((o) => { o.visible = false; });
    hideAll();
    out.nothing = time();
    for (const o of root.children) {
      if (!shown.includes(o)) continue;
      const label = o.name || o.type;
      const parts = o.children.filter((c) => shown.includes(c));
      o.visible = true;
      parts.forEach((c) => { c.visible = true; });
      out[`only ${label}`] = time();
      if (o.isGroup && parts.length > 1) {
        parts.forEach((c) => { c.visible = false; });
        parts.forEach((c, i) => { c.visible = true; out[`only ${label}/${c.name || c.type}#${i}`] = time(); c.visible = false; });
      }
      hideAll();
    }
    shown.forEach((o) => { o.visible = true; });
    {   // what the compositor does with every frame of a software-composited WebGL canvas: read it all back
      const w = renderer.domElement.width, h = renderer.domElement.height, buf = new Uint8Array(w * h * 4);
      out.full_readback = time(() => gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, buf));
    }
    if (layered) {
      out.layered_static_redrawn = time(() => { markStatic(); drawLayered(); });
      for (const pv of paintViews.values()) {   // a paint state: its colours uploaded, its part of the layer redrawn
        out[`layered_paint_${pv.id}`] = time(() => {
          pv.colorAttr.clearUpdateRanges(); pv.colorAttr.needsUpdate = true; markStatic(pv.object); drawLayered();
        });
        out[`layered_paint_${pv.id}_no_upload`] = time(() => { markStatic(pv.object); drawLayered(); });
      }
      out.layered_dynamic_full = time(() => { lastRect = null; drawLayered(); });
      out.layered_dynamic_rect = time(() => drawLayered());
    }
    camera.layers.enableAll();
    markStatic();
    lastRect = null;
    requestDraw();
    return out;
  },
  // where a mocap-world point is drawn, in CSS pixels of the page
  project(p) {
    root.updateMatrixWorld(true);
    const v = new THREE.Vector3(p[0], p[1], p[2]).applyMatrix4(root.matrixWorld).project(camera);
    const r = display.getBoundingClientRect();
    return { x: r.left + (v.x + 1) / 2 * r.width, y: r.top + (1 - v.y) / 2 * r.height, visible: Math.abs(v.z) <= 1 };
  },
});

resize();
loadScene().catch((e) => { S.sceneError = String(e); S.errors.push(String(e)); }).finally(connect);
