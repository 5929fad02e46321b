"""The page in a real browser (Debian's chromium under Playwright) against a
running hhr-viewer on a private bus: messages published on the bus change what
is drawn (state via window.hhrViewerState, colours via screenshot pixels).
Screenshots go to test-output/viewer/."""
from __future__ import annotations

import io
import math
import time
from pathlib import Path

import lcm
import numpy as np
import pytest
from PIL import Image

from hhr import msgs
from hhr.viewer import example_scene, feed, heatmap_density
from hhr.viewer.launch import CHROMIUM, CHROMIUM_ARGS, Viewer

OUT = Path(__file__).resolve().parents[2] / "test-output" / "viewer"
pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian's chromium (tools/apt-packages.txt)")


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


class Session:
    """A viewer process, a page on it and a publisher on the same private bus."""

    def __init__(self, browser, lcm_url, tmp_path, scene, control=False, query="aa=0"):
        self.scene = scene
        self.viewer = Viewer(lcm_url, scene, tmp_path)
        self.lc = lcm.LCM(lcm_url)
        self.page = browser.new_page(viewport={"width": 960, "height": 540})
        self.errors = []
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        url = self.viewer.control_url if control else self.viewer.url
        self.page.goto(url + (("&" if control else "?") + query if query else ""))
        self.page.wait_for_function("window.hhrViewerState && hhrViewerState.connected && hhrViewerState.sceneLoaded",
                                    timeout=15000)
        self.settle()   # the scene's first frame is on screen

    def state(self, expr: str):
        return self.page.evaluate(f"hhrViewerState.{expr}")

    def publish(self, channel, msg):
        self.lc.publish(channel, msg.encode())

    def wait(self, js: str, timeout=30000):
        self.page.wait_for_function(js, timeout=timeout)

    def settle(self):
        """Wait until what was applied is drawn, and two more animation frames have gone by
        (the page draws only when something changed; the drawn frame is then on screen)."""
        r = self.state("renders")   # (a moving view is never idle: then two more drawn frames)
        self.wait(f"hhrViewerState.pending === 0 && (!hhrViewerState.drawPending || hhrViewerState.renders >= {r + 2})")
        self.page.evaluate("new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)))")

    def shot(self, name: str) -> np.ndarray:
        OUT.mkdir(parents=True, exist_ok=True)
        png = self.page.screenshot(path=str(OUT / f"{name}.png"))
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)

    def px(self, img, p, r=1) -> np.ndarray:
        """Median colour (0..255) of a (2r+1)^2 patch around where mocap point p is drawn."""
        s = self.page.evaluate("p => hhrViewerState.project(p)", list(p))
        x, y = int(round(s["x"])), int(round(s["y"]))
        patch = img[y - r:y + r + 1, x - r:x + r + 1].reshape(-1, 3)
        return np.median(patch, axis=0)

    def close(self):
        self.page.close()
        rc, err = self.viewer.close()
        assert not self.errors, self.errors
        assert rc == 0, err


@pytest.fixture
def session(browser, lcm_url, tmp_path):
    made = []

    def make(scene, **kw):
        s = Session(browser, lcm_url, tmp_path, scene, **kw)
        made.append(s)
        return s
    yield make
    for s in made:
        s.close()


def is_red(c):
    return c[0] > 180 and c[1] < 90 and c[2] < 90


def is_green(c):
    return c[1] > 150 and c[0] < 90 and c[2] < 110


def is_blue(c):
    return c[2] > 180 and c[0] < 90 and c[1] < 120


def is_white(c):
    return min(c) > 220


def line_point(scene, lid, frac):
    pts = np.array(next(l for l in scene["lines"] if l["id"] == lid)["points"])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate([[0], np.cumsum(seg)])
    s = frac * cum[-1]
    return [float(np.interp(s, cum, pts[:, k])) for k in range(3)]


def test_lines_turn_green_as_progress_arrives(session):
    sc = example_scene()
    sc.pop("meshes")                      # nothing behind the lines
    s = session(sc)
    assert all(l["red"] == 1 for l in s.state("lines"))
    img = s.shot("lines-before")
    assert is_red(s.px(img, line_point(sc, 0, 0.5))), s.px(img, line_point(sc, 0, 0.5))

    s.publish("LINE_PROGRESS", feed.line(1_000_000, 0, 1.0, 0.0, 6, 1))      # line 0 drawn
    s.publish("LINE_PROGRESS", feed.line(1_000_001, 2, 0.5, 0.0, 6, 1))      # line 2 half, from its start
    s.publish("LINE_PROGRESS", feed.line(1_000_002, 4, 0.0, 0.25, 6, 1))     # line 4 a quarter, from its end
    s.wait("hhrViewerState.lines.find(l => l.id === 4).ec === 0.25")
    s.settle()
    lines = {l["id"]: l for l in s.state("lines")}
    assert lines[0]["done"] and lines[0]["green"] == 1
    assert lines[2]["green"] == pytest.approx(0.5) and not lines[2]["done"]
    assert lines[1]["red"] == 1
    img = s.shot("lines-after")
    assert is_green(s.px(img, line_point(sc, 0, 0.5)))
    assert is_green(s.px(img, line_point(sc, 2, 0.2))) and is_red(s.px(img, line_point(sc, 2, 0.8)))
    assert is_red(s.px(img, line_point(sc, 4, 0.3))) and is_green(s.px(img, line_point(sc, 4, 0.9)))
    assert is_red(s.px(img, line_point(sc, 1, 0.5)))
    assert s.state("unknownLines") == 0


def _region_of_faces(mesh):
    """Faces of the example panel split into thirds along world y: 0 y < -0.1, 1 middle, 2 y > 0.1.

    Seen from the viewer's default camera (looking along +x, z up), +y is on the left."""
    v = np.array(mesh["vertices"])
    c = v[np.array(mesh["faces"])].mean(axis=1)
    return np.digitize(c[:, 1], [0.1, -0.1][::-1]), c   # 0: y < -0.1, 1: middle, 2: y > 0.1


def test_paint_colours_follow_paint_state(session):
    sc = example_scene(n_faces=2000)
    sc.pop("lines")
    mesh = sc["meshes"][0]
    region, centres = _region_of_faces(mesh)
    nf = len(region)
    s = session(sc)
    # target pattern: the lower half of the panel (z < 0.9); above it is outside the target
    req = (centres[:, 2] < 0.9).astype(np.float32)
    # y > 0.1: no paint yet; middle: the right dose; y < -0.1: twice the dose
    dose = np.choose(region, [2.0, 1.0, 0.0]).astype(np.float32) * req
    s.publish("PAINT_STATE", feed.paint(2_000_000, "target", dose, req))
    s.wait("hhrViewerState.paint[0] && hhrViewerState.paint[0].u === 2000000")
    s.settle()
    probe = {name: np.array([0.8, y, 0.8]) for name, y in (("y+", 0.2), ("mid", 0.0), ("y-", -0.2))}
    img = s.shot("paint-1")
    assert is_blue(s.px(img, probe["y+"], 2)), s.px(img, probe["y+"], 2)
    assert is_green(s.px(img, probe["mid"], 2)), s.px(img, probe["mid"], 2)
    assert is_red(s.px(img, probe["y-"], 2)), s.px(img, probe["y-"], 2)
    assert is_white(s.px(img, [0.8, 0.0, 1.0], 2))        # outside the target, unpainted
    i_unpainted = int(np.argmin(np.linalg.norm(centres - probe["y+"], axis=1)))
    assert s.page.evaluate(f"hhrViewerState.faceColor('target', {i_unpainted})") == pytest.approx([0, 0.2, 1], abs=1e-6)

    # the next state: the unpainted third gets its dose, the overdose is gone, overspray lands outside the target
    dose2 = np.where(req > 0, 1.0, 1.0).astype(np.float32)
    s.publish("PAINT_STATE", feed.paint(2_100_000, "target", dose2, req, seq=1))
    s.wait("hhrViewerState.paint[0].u === 2100000")
    s.settle()
    img = s.shot("paint-2")
    assert is_green(s.px(img, probe["y+"], 2)) and is_green(s.px(img, probe["y-"], 2))
    assert is_red(s.px(img, [0.8, 0.0, 1.0], 2))          # outside the target at a full dose: red
    assert s.state("paint[0].n") == nf


def test_heatmap_matches_reference_density(session):
    sc = example_scene()
    sc.pop("meshes")
    s = session(sc)
    s.page.click("#view-heatmap")
    assert s.state("drawingView") == "heatmap"
    progress = {0: (1.0, 0.0, True), 1: (0.3, 0.2, False), 5: (0.0, 0.5, False)}
    for lid, (a, b, done) in progress.items():
        s.publish("LINE_PROGRESS", feed.line(3_000_000 + lid, lid, a, b, 6, 1))
    s.wait("hhrViewerState.lines.find(l => l.id === 5).ec === 0.5")
    # hhr-viewer computes the map with the octree's radius query (hhr/viewer/heatmap.py) and
    # sends it after the progress that changed it; the page shows what it got
    s.wait("hhrViewerState.heatmap.u === 3000005")
    s.settle()
    hm = s.state("heatmap")
    ref = heatmap_density(sc, progress)     # the brute-force reference: every line stepped, no octree
    got = np.array(hm["density"])
    assert got.shape == ref.shape == (sc["heatmap"]["nx"], sc["heatmap"]["ny"])
    assert ref.sum() > 0.5
    assert not np.allclose(got, heatmap_density(sc))   # the progress is on the map
    np.testing.assert_allclose(got, ref, atol=1e-6)
    full = heatmap_density(sc)
    assert hm["max"] == pytest.approx(full.max(), rel=1e-6)
    img = s.shot("heatmap")
    # the densest pixel still to draw is drawn warm, an empty one shows the background
    wp = sc["work_plane"]
    o, xa, ya, cell = (np.array(sc["heatmap"]["origin"]), np.array(wp["x_axis"]), np.array(wp["y_axis"]),
                       sc["heatmap"]["cell_m"])
    i, j = np.unravel_index(np.argmax(ref), ref.shape)
    hot = s.px(img, o + (i + 0.5) * cell * xa + (j + 0.5) * cell * ya, 2)
    ie, je = np.argwhere(ref == 0)[0]
    empty = s.px(img, o + (ie + 0.5) * cell * xa + (je + 0.5) * cell * ya, 2)
    assert hot[0] > 150 and hot[0] > hot[2], hot
    assert np.all(np.abs(empty - img[5, 5]) < 12), (empty, img[5, 5])   # the background


def test_secondary_view_follows_the_robot_pose(session):
    sc = example_scene()
    s = session(sc)
    wp, robot = sc["work_plane"], sc["robot"]
    R = robot["reach_radius_m"]
    centre_on_plane = np.array(wp["origin"]) + [0, -0.2, 0.15]
    # reach centre is 0.15 m ahead of the body along body x (identity orientation)
    body = centre_on_plane - np.array(robot["reach_centre_body"])
    s.publish("STATE_ROBOT", feed.state(4_000_000, body))
    s.publish("TRUTH_TIP", feed.rigid_body(4_000_000, centre_on_plane))
    s.wait("hhrViewerState.secondary && hhrViewerState.secondary.quality !== null")
    sec = s.state("secondary")
    assert sec["quality"] == pytest.approx(1.0, abs=1e-6) and sec["r_int"] == pytest.approx(R, abs=1e-6)
    assert sec["cross"] == pytest.approx(list(centre_on_plane))
    s.settle()
    img = s.shot("secondary-well-placed")
    on_circle = np.array(sec["foot"]) + sec["r_int"] * np.array(wp["x_axis"])
    assert is_green(s.px(img, on_circle)), s.px(img, on_circle)
    # 2/3 of the radius too far and turned 30 degrees: smaller circle, tool not square to the plane
    yaw = math.radians(30)
    q = feed.quat_z(yaw)
    offset = R * 2 / 3
    rc = np.array([math.cos(yaw), math.sin(yaw), 0]) * robot["reach_centre_body"][0]
    body2 = centre_on_plane - [offset, 0, 0] - rc
    s.publish("STATE_ROBOT", feed.state(4_010_000, body2, q))
    s.wait("hhrViewerState.secondary.quality < 0.99")
    sec = s.state("secondary")
    r_int = math.sqrt(R * R - offset ** 2)
    assert sec["r_int"] == pytest.approx(r_int, abs=1e-6)
    assert sec["quality"] == pytest.approx(r_int / R * math.cos(yaw), abs=1e-6)
    s.settle()
    img = s.shot("secondary-poorly-placed")
    c = s.px(img, np.array(sec["foot"]) + sec["r_int"] * np.array(wp["x_axis"]))
    assert c[0] > 80 and c[1] > 80 and c[2] < 110, c     # between red and green: orange-yellow


def test_trial_controls_and_views(session, lcm_url):
    sc = example_scene()
    got = []
    lc = lcm.LCM(lcm_url)
    lc.subscribe("TRIAL", lambda ch, data: got.append(msgs.trial_event2_t.decode(data)))
    # read-only page: the controls are disabled
    ro = session(sc)
    assert ro.page.is_disabled("#trial-start") and not ro.state("control")
    ro.page.close()
    s = session(sc, control=True)
    assert s.state("control") and not s.page.is_disabled("#trial-start")
    s.page.fill("#f-task", "sweep-0")
    s.page.fill("#f-condition", "view=detailed")
    s.page.fill("#f-participant", "3")
    s.page.click("#trial-start")
    deadline = time.monotonic() + 20
    while not got and time.monotonic() < deadline:
        lc.handle_timeout(50)
    assert got and got[0].event == msgs.trial_event2_t.EVENT_START and got[0].participant == 3
    # the viewer hears its own event back on the bus and shows the detailed view
    s.wait("hhrViewerState.trialView === 'detailed'")
    # bars 0.1 m apart slide along the 0.7 m path at the trial's 0.3 m/s of bus time
    s.publish("STATE_ROBOT", feed.state(got[0].utime + 1_000_000, [0, 0, 1]))   # bus time moves on
    s.wait("hhrViewerState.lastId.STATE_ROBOT > 0")
    s.settle()
    b1 = s.state("trialBars")
    assert b1["visible"] in (7, 8) and b1["speed"] == 0.3
    assert b1["t"] >= 1.0 and b1["offset"] == pytest.approx((b1["t"] * 0.3) % 0.1, abs=1e-9)
    s.settle()
    b2 = s.state("trialBars")
    assert b2["t"] > b1["t"]               # moving between frames, extrapolated from the newest bus time
    s.shot("trial-detailed")
    # basic view: direction only (published by a study runner, not the page)
    s.publish("TRIAL", feed.trial(got[0].utime + 2_000_000, msgs.trial_event2_t.EVENT_START, "sweep-0", "view=basic", 1))
    s.wait("hhrViewerState.trialView === 'basic'")
    assert s.state("trialBars")["n"] == 0
    s.settle()
    s.shot("trial-basic")
    s.page.click("#trial-stop")
    s.wait("hhrViewerState.trialView === null && hhrViewerState.trial.event === 2")
    # the operator panel lists the rig's processes from RIG_STATUS (the viewer reports itself)
    s.wait("hhrViewerState.processes.some(p => p.proc === 'viewer')")
    assert s.page.inner_text("#procs").count("viewer") >= 1


def test_alignment_places_the_world(session):
    sc = example_scene()
    s = session(sc)
    before = np.array(s.state("rootMatrix")).reshape(4, 4).T
    m = msgs.alignment2_t()
    m.utime, m.status = 5_000_000, msgs.alignment2_t.STATUS_ALIGNED
    m.pos, m.quat = [0.5, -0.2, 0.1], [math.cos(0.3), 0, 0, math.sin(0.3)]
    m.marker_quat = [1, 0, 0, 0]
    s.publish("AR_ALIGNMENT", m)
    s.wait("hhrViewerState.alignment && hhrViewerState.alignment.status === 2")
    T = np.array(s.state("rootMatrix")).reshape(4, 4).T   # three.js stores column-major
    # T = inverse(T_mocap_headsetworld): a point at the alignment's origin lands on the headset-world origin
    p = T @ np.array([0.5, -0.2, 0.1, 1])
    np.testing.assert_allclose(p[:3], 0, atol=1e-9)
    assert not np.allclose(T, before)
    s.settle()
    s.shot("aligned")


def test_page_follows_the_simulated_world(session, lcm_url):
    """With hhr-sim on the bus (no estimator), the robot's true pose drives the secondary view."""
    import subprocess
    import sys
    s = session(example_scene())
    sim = subprocess.Popen([sys.executable, "-m", "hhr.sim.process", "--config", "config/sim/world.toml",
                            "--duration", "30", "--quiet", "--lcm-url", lcm_url],
                           cwd=Path(__file__).resolve().parents[2], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        s.wait("(hhrViewerState.lastId.TRUTH_ROBOT || 0) > 0", timeout=20000)
        c1 = s.state("secondary.centre")
        # the hand moves the robot: the reach sphere follows
        s.page.wait_for_function("c1 => hhrViewerState.secondary.centre.some((v, i) => Math.abs(v - c1[i]) > 1e-6)",
                                 arg=c1, timeout=10000)
        s.settle()
        s.shot("sim-world")
        assert s.state("counts.state") > 1
    finally:
        sim.terminate()
        sim.wait(10)


@pytest.mark.parametrize("supported", [True, False])
def test_ar_button_only_where_immersive_ar_is_offered(browser, lcm_url, tmp_path, supported):
    """Headless chromium has no XR device: a stand-in navigator.xr says whether immersive-ar is offered."""
    v = Viewer(lcm_url, example_scene(n_faces=50), tmp_path)
    page = browser.new_page(viewport={"width": 640, "height": 360})
    page.add_init_script(f"""Object.defineProperty(navigator, 'xr', {{ value: {{
        isSessionSupported: async (mode) => mode === 'immersive-ar' && {str(supported).lower()},
        addEventListener() {{}}, removeEventListener() {{}} }} }});""")
    try:
        page.goto(v.url + "?aa=0")
        page.wait_for_function("window.hhrViewerState && hhrViewerState.connected")
        if supported:
            page.wait_for_function("document.querySelector('#ARButton')?.textContent === 'START AR'", timeout=5000)
            # WebXR needs the WebGL canvas itself: a page shown through readbacks switches to it
            assert not page.evaluate("hhrViewerState.readback")
            assert page.evaluate("document.querySelector('#view canvas').getContext('webgl2') !== null")
        else:
            page.wait_for_timeout(300)   # the answer is a resolved promise: long since applied
            assert page.query_selector("#ARButton") is None
            # headless chromium renders with SwiftShader: the page shows readbacks in a 2D canvas
            assert page.evaluate("hhrViewerState.readback")
            assert page.evaluate("document.querySelector('#view canvas').getContext('2d') !== null")
    finally:
        page.close()
        rc, err = v.close()
        assert rc == 0, err


def test_heatmap_grid_derived_when_the_scene_has_none(session):
    sc = example_scene()
    sc.pop("meshes")
    sc.pop("heatmap")
    s = session(sc)
    hm = s.state("heatmap")
    grid = hm["grid"]
    assert grid["cell_m"] == pytest.approx(2 * sc["robot"]["reach_radius_m"])
    sc["heatmap"] = {k: grid[k] for k in ("origin", "cell_m", "nx", "ny")}
    s.wait("hhrViewerState.heatmap.max > 0")
    hm = s.state("heatmap")
    ref = heatmap_density(sc)
    # every line inside the derived grid: the whole task's length is on the map
    total = sum(np.linalg.norm(np.diff(np.array(l["points"]), axis=0), axis=1).sum() for l in sc["lines"])
    assert ref.sum() == pytest.approx(total, rel=1e-6)
    np.testing.assert_allclose(np.array(hm["density"]), ref, atol=1e-6)


def test_layered_drawing_shows_what_a_full_redraw_shows(session, lcm_url):
    """On a software renderer the page keeps the static layer (the mesh, lines, grid)
    and redraws only around what moves: the picture must be the one a full redraw
    draws, and frames with only poses new must not draw the mesh again."""
    sc = example_scene(n_faces=2000)
    full = session(sc, query="aa=0&layers=0")
    lay = session(sc, query="aa=0&layers=1")                     # shown through readbacks into a 2D canvas
    direct = session(sc, query="aa=0&layers=1&present=canvas")   # layered on the WebGL canvas itself
    assert lay.state("layered") and not full.state("layered")
    assert lay.state("readback") and not direct.state("readback") and direct.state("layered")
    nf = len(sc["meshes"][0]["faces"])
    req = (np.arange(nf) % 5 < 3).astype(np.float32)
    lc = lcm.LCM(lcm_url)
    lc.publish("PAINT_STATE", feed.paint(5_000_000, "target", np.linspace(0, 2, nf, dtype=np.float32), req).encode())
    for s in (full, lay, direct):
        s.wait("hhrViewerState.paint[0] !== null")
    d0 = lay.state("staticDraws")
    r0 = lay.state("renders")
    wp = sc["work_plane"]
    for k in range(40):   # the robot moves in front of the plate; nothing static changes
        p = np.array(wp["origin"]) + [-0.15, -0.1 - 0.004 * k, 0.1]
        lc.publish("STATE_ROBOT", feed.state(5_100_000 + 10_000 * k, p).encode())
        lc.publish("TRUTH_TIP", feed.rigid_body(5_100_000 + 10_000 * k, p + [0.15, 0, 0]).encode())
        time.sleep(0.01)
    for s in (full, lay, direct):
        s.wait("hhrViewerState.lastId.STATE_ROBOT > 0 && hhrViewerState.secondary.centre !== undefined")
        s.wait(f"hhrViewerState.secondary.centre[1] < {float(np.array(wp['origin'])[1] - 0.1 - 0.004 * 39) + 1e-6}")
        s.settle()
    assert lay.state("renders") > r0 and lay.state("staticDraws") - d0 <= 2, (lay.state("renders"), r0,
                                                                             lay.state("staticDraws"), d0)
    w = 960 - 320   # the canvas, left of the panel
    a, b = full.shot("layers-off")[:, :w], lay.shot("layers-on")[:, :w]
    c = direct.shot("layers-on-canvas")[:, :w]
    for other in (b, c):
        diff = np.abs(a - other).sum(axis=2)
        assert (diff > 30).mean() < 0.002, (diff > 30).mean()
    # a resized window: the layered pages draw all of it again (a 2D canvas is cleared when sized)
    for s in (full, lay, direct):
        r = s.state("renders")
        s.page.set_viewport_size({"width": 800, "height": 500})
        s.wait(f"hhrViewerState.renders > {r}")
        s.settle()
    w = 800 - 320
    a = full.shot("layers-off-resized")[:, :w]
    for name, s in (("layers-on-resized", lay), ("layers-on-canvas-resized", direct)):
        diff = np.abs(a - s.shot(name)[:, :w]).sum(axis=2)
        assert (diff > 30).mean() < 0.002, (name, (diff > 30).mean())
    # a paint state as the last change: its frame redraws the plate's rectangle and must still
    # show the robot's objects over it
    lc.publish("PAINT_STATE", feed.paint(6_000_000, "target", np.linspace(2, 0, nf, dtype=np.float32), req, seq=1).encode())
    for s in (full, lay, direct):
        s.wait("hhrViewerState.paint[0].u === 6000000")
        s.settle()
    a = full.shot("layers-off-painted")[:, :w]
    for name, s in (("layers-on-painted", lay), ("layers-on-canvas-painted", direct)):
        diff = np.abs(a - s.shot(name)[:, :w]).sum(axis=2)
        assert (diff > 30).mean() < 0.002, (name, (diff > 30).mean())


def _status(proc, state, exit_code, rig="spray-sim"):
    m = msgs.process_status_t()
    m.utime, m.rig, m.process, m.host, m.reporter = int(time.time() * 1e6), rig, proc, "localhost", "runner"
    m.state, m.pid, m.restarts, m.exit_code, m.cpu_pct, m.rss_mb, m.uptime_s = state, 0, 0, exit_code, 0.0, 0.0, 0.0
    m.message, m.n_counters, m.counter_name, m.counter_value = "", 0, [], []
    return m


def test_spray_rig_panel_shows_its_own_controls_and_a_one_shot_exit_is_not_an_error(session):
    """On a spray scene (a mesh, no drawing lines): no drawing-view buttons, the trial form
    preset to the spray study; viewer-scene's normal exit (code 0) is 'done', not red,
    while a non-zero exit is."""
    sc = example_scene(n_faces=500)
    sc.pop("lines")
    sc.pop("trials", None)
    s = session(sc, control=True)
    assert s.page.is_hidden("#drawing-view")
    assert s.page.input_value("#f-study") == "spray-assistance"
    T = msgs.process_status_t
    s.publish("RIG_STATUS", _status("viewer-scene", T.STATE_EXITED, 0))
    s.publish("RIG_STATUS", _status("paint", T.STATE_EXITED, 3))
    s.wait("hhrViewerState.processes.some(p => p.proc === 'paint')")
    s.wait("document.querySelectorAll('#procs tr').length >= 2")
    ok = s.page.eval_on_selector("#procs tr.st-done", "e => getComputedStyle(e.cells[1]).color")
    bad = s.page.eval_on_selector("#procs tr.st-exited-error", "e => getComputedStyle(e.cells[1]).color")
    assert "done" in s.page.inner_text("#procs tr.st-done") and "viewer-scene" in s.page.inner_text("#procs tr.st-done")
    assert bad == "rgb(238, 102, 102)" and ok != bad


def test_drawing_scene_keeps_the_drawing_view(session):
    s = session(example_scene())
    assert not s.page.is_hidden("#drawing-view")
