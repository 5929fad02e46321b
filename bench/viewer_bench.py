"""The viewer benchmark (run by bench/viewer.sh; --help for the knobs).

A publisher on a private LCM port sends STATE_ROBOT and TRUTH_TIP at 100 Hz and
PAINT_STATE of a ~20k-face mesh at 10 Hz, each stamped with the wall clock
(utime = publish time, us). The page logs, for every message it applied, when
it applied it and when the next frame was drawn (hhrViewerState.appliedSince),
on the same clock (performance.timeOrigin + now()). latency = the time the page's
handler finished applying it - utime (LCM, hhr-viewer's decode/encode, the
WebSocket, the page's decode and apply); drawn latency adds the wait for and
the time of the next rendered frame. Frame rate = frames rendered per second while the load runs (the page
renders on demand, and under this load every frame has something new), the
median of the per-second figures.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil

from hhr.benchtime import Plan
from hhr.viewer.launch import CHROMIUM, CHROMIUM_ARGS, Viewer   # as the viewer's integration tests

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))   # serial_bench's stall probe, viewer_trace

BROWSER_START_S = 10.0   # headless chromium's start on this machine
PAGE_LOAD_S = 5.0        # a page's load (scene, mesh) before a run's warm-up


def publisher(lc, mesh_id, nf, seconds, stop):
    from hhr.viewer import feed
    req = (np.arange(nf) % 5 < 3).astype(np.float32)
    base = np.linspace(0, 2, nf, dtype=np.float32)
    t0 = time.monotonic()
    k = 0
    while not stop.is_set():
        due = t0 + k * 0.01
        now = time.monotonic()
        if now - t0 > seconds:
            break
        if due > now:
            time.sleep(due - now)
        u = time.time_ns() // 1000
        t = k * 0.01
        pos = [0.25 + 0.02 * math.sin(t), 0.1 * math.sin(0.5 * t), 1.05]
        lc.publish("STATE_ROBOT", feed.state(u, pos).encode())
        lc.publish("TRUTH_TIP", feed.rigid_body(u, [pos[0] + 0.15, pos[1], pos[2]]).encode())
        if k % 10 == 0:
            paint = (base + 0.05 * (k // 10)) % 2.5
            m = feed.paint(time.time_ns() // 1000, mesh_id, paint, req, seq=k // 10)
            lc.publish("PAINT_STATE", m.encode())
        k += 1


def run_once(browser, url, lc, mesh_id, nf, seconds, warmup_s, query, viewport, viewer_pid=None, trace=None):
    page = browser.new_page(viewport=viewport)
    page.goto(f"{url}?{query}")
    page.wait_for_function("window.hhrViewerState && hhrViewerState.connected && hhrViewerState.sceneLoaded",
                           timeout=30000)
    stop = threading.Event()
    th = threading.Thread(target=publisher, args=(lc, mesh_id, nf, seconds, stop), daemon=True)
    th.start()
    time.sleep(warmup_s)
    # the machine's own stalls over the measurement (bench-serial's probe): a latency sample that
    # one overlaps waited for the host, not for hhr; latency_p99_unstalled_ms leaves those out
    from serial_bench import StallProbe
    probe = StallProbe(Path(tempfile.mkdtemp(prefix="hhr-bench-viewer-stalls-")))
    k0 = page.evaluate("hhrViewerState.appliedCount")
    proc = psutil.Process(viewer_pid) if viewer_pid else None
    if proc:
        proc.cpu_percent()
    fps, raf = [], []
    if trace:
        from viewer_trace import CATEGORIES
        browser.start_tracing(page=page, path=trace, categories=CATEGORIES.split(","))
    t_end = time.monotonic() + seconds - warmup_s - 0.5
    chrome = [c for c in psutil.Process().children(recursive=True) if "chrom" in c.name()]

    def chrome_cpu_s():
        tot = 0.0
        for c in chrome:
            try:
                t = c.cpu_times()
                tot += t.user + t.system
            except psutil.Error:
                pass
        return tot
    cpu0 = chrome_cpu_s()
    f0 = page.evaluate("[hhrViewerState.renders, hhrViewerState.frames, performance.now()]")
    fstart = f0
    while time.monotonic() < t_end:
        time.sleep(1.0)
        # frames drawn with something new in them per second (the page renders on demand),
        # and animation-frame callbacks per second (the rate the browser offers frames)
        f1 = page.evaluate("[hhrViewerState.renders, hhrViewerState.frames, performance.now()]")
        dt = (f1[2] - f0[2]) / 1000
        fps.append((f1[0] - f0[0]) / dt)
        raf.append((f1[1] - f0[1]) / dt)
        f0 = f1
    # the browser's CPU time (all its processes: page, GPU/SwiftShader, compositor) per frame
    # drawn: what a frame costs, whatever share of the machine the browser got
    cpu_ms_per_frame = 1000 * (chrome_cpu_s() - cpu0) / max(1, f0[0] - fstart[0])
    if trace:
        browser.stop_tracing()
    cpu = proc.cpu_percent() if proc else None
    applied = page.evaluate(f"hhrViewerState.appliedSince({k0})")
    mono_to_wall_ns = time.time_ns() - time.monotonic_ns()
    stalls, _ = probe.stop()
    stalls = [(a + mono_to_wall_ns, b + mono_to_wall_ns) for a, b in stalls]
    stall_fig = probe.summary()
    errors = page.evaluate("hhrViewerState.errors")
    aa = page.evaluate("hhrViewerState.antialias")
    print("viewer bench: page main-thread ms:", json.dumps(page.evaluate("hhrViewerState.timing")), file=sys.stderr)
    stop.set()
    th.join()
    page.close()
    chans = ("STATE_ROBOT", "TRUTH_TIP", "PAINT_STATE")
    # applied: the page's handler has run (the scene objects are updated);
    # drawn: the first frame rendered after that
    lat = {ch: [a["recv"] - a["u"] / 1000 for a in applied if a["ch"] == ch] for ch in chans}
    drawn = {ch: [a["frame"] - a["u"] / 1000 for a in applied if a["ch"] == ch] for ch in chans}
    from serial_bench import unstalled
    spans = [(int(a["u"] * 1000), int(a["recv"] * 1e6)) for a in applied if a["ch"] in chans]
    stall_fig["unstalled"] = unstalled(spans, stalls)
    return lat, drawn, fps, errors, aa, cpu, raf, cpu_ms_per_frame, stall_fig


def server_only(viewer_url, lc, mesh_id, nf, seconds):
    """The server's share: the same load read by a Python WebSocket client (no page, no render)."""
    import asyncio

    import aiohttp
    stop = threading.Event()
    th = threading.Thread(target=publisher, args=(lc, mesh_id, nf, seconds + 1.0, stop), daemon=True)
    lat = []

    async def run():
        async with aiohttp.ClientSession() as s, s.ws_connect(viewer_url.rstrip("/") + "/ws") as ws:
            await ws.receive()
            th.start()
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                msg = await ws.receive(timeout=5)
                now_ms = time.time_ns() / 1e6
                if msg.type == aiohttp.WSMsgType.TEXT:
                    f = json.loads(msg.data)
                    if f.get("t") in ("state", "body"):
                        lat.append(now_ms - f["u"] / 1000)
    asyncio.run(run())
    stop.set()
    th.join()
    return lat


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--faces", type=int, default=20000, help="spray target faces (default 20000)")
    p.add_argument("--seconds", type=float, default=10.0, help="load duration per run (default 10)")
    p.add_argument("--repeats", type=int, default=3, help="runs; figures are medians over runs (default 3)")
    p.add_argument("--baseline-faces", type=int, default=2000, help="faces of the baseline run's mesh (default 2000)")
    p.add_argument("--width", type=int, default=1280)
    p.add_argument("--height", type=int, default=720)
    p.add_argument("--aa", choices=["auto", "on", "off"], default="auto",
                   help="antialiasing (the page's default, auto: off on a software renderer)")
    p.add_argument("--compare", metavar="QUERY", action="append", default=[],
                   help="also run the main load with these page options (e.g. loop=raf: draw in the animation "
                   "frame, the old way), interleaved; its figures are compare_*")
    p.add_argument("--compare-web", metavar="DIR", action="append", default=[],
                   help="also run the main load against another build of the page (a build/viewer/web/dist "
                   "of another revision), interleaved; its figures are compare_* with query web:DIR")
    p.add_argument("--trace", metavar="DIR", help="after the measured runs, one more run per setup with a "
                   "Chromium trace into DIR, summarised on stderr (bench/viewer_trace.py); tracing slows the page")
    a = p.parse_args(argv)
    import lcm
    from playwright.sync_api import sync_playwright

    from hhr.viewer import example_scene
    port = 7700 + (int(time.time()) % 200)
    tmp = Path(tempfile.mkdtemp(prefix="hhr-bench-viewer-"))
    # the load, and a baseline in the same run: the same load with a tenth of the mesh
    # (interleaved, so both see the same machine), which says what the mesh size costs
    setups = []
    aa_q = {"auto": "", "on": "aa=1", "off": "aa=0"}[a.aa]
    variants = [(a.faces, aa_q, None), (a.baseline_faces, aa_q, None)]   # (faces, page query, page build)
    for c in a.compare:     # the main load again with other page options (e.g. loop=raf), same run
        variants.append((a.faces, "&".join(x for x in (aa_q, c) if x), None))
    for d in a.compare_web:  # ... or with another revision's page
        if not (Path(d) / "index.html").is_file():
            p.error(f"--compare-web {d}: no index.html there (a build/viewer/web/dist)")
        variants.append((a.faces, aa_q, str(Path(d).resolve())))
    for i, (faces, query, web) in enumerate(variants):
        url = f"udpm://239.255.76.67:{port + i}?ttl=0&recv_buf_size=4194304"
        sc = example_scene(n_faces=faces)
        (tmp / str(i)).mkdir()
        extra = ("--web-dir", web) if web else ()
        setups.append({"url": url, "scene": sc, "viewer": Viewer(url, sc, tmp / str(i), *extra), "lc": lcm.LCM(url),
                       "runs": [], "query": query})
    rcs = []
    # the runs about to be done: each is its load's seconds + 2 s of warm-up + the page's load
    steps = [("browser start", BROWSER_START_S)]
    steps += [(f"run {r + 1} setup {i}", a.seconds + 2.0 + PAGE_LOAD_S) for r in range(a.repeats)
              for i in range(len(setups))]
    if a.trace:
        steps += [(f"trace {i}", min(a.seconds, 6.0) + 2.0 + 2 * PAGE_LOAD_S) for i in range(len(setups))]
    steps.append(("server alone", 4.0 + 1.0))
    plan = Plan("viewer", steps, f"{a.repeats} x {len(setups)} page runs of {a.seconds:g} s + 2 s warm-up + "
                f"~{PAGE_LOAD_S:g} s page load each, ~{BROWSER_START_S:g} s to start the browser",
                quick="bench/run viewer --repeats 1 --seconds 4" if a.repeats > 1 or a.seconds > 4 else "").start()
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
            plan.done()
            for _ in range(a.repeats):
                for st in setups:
                    mesh = st["scene"]["meshes"][0]
                    st["runs"].append(run_once(browser, st["viewer"].url, st["lc"], mesh["id"], len(mesh["faces"]),
                                               a.seconds, 2.0, st["query"],
                                               {"width": a.width, "height": a.height}, st["viewer"].proc.pid))
                    plan.done()
            if a.trace:
                from viewer_trace import summarise
                Path(a.trace).mkdir(parents=True, exist_ok=True)
                for i, st in enumerate(setups):
                    mesh = st["scene"]["meshes"][0]
                    path = str(Path(a.trace) / f"viewer-{i}-{len(mesh['faces'])}-faces.json")
                    run_once(browser, st["viewer"].url, st["lc"], mesh["id"], len(mesh["faces"]), min(a.seconds, 6.0),
                             2.0, st["query"], {"width": a.width, "height": a.height}, trace=path)
                    print(f"viewer bench: trace {path}:", json.dumps(summarise(path)), file=sys.stderr)
                    plan.done()
            browser.close()
        mesh = setups[0]["scene"]["meshes"][0]
        srv = server_only(setups[0]["viewer"].url, setups[0]["lc"], mesh["id"], len(mesh["faces"]), 4.0)
        plan.done()
    finally:
        for st in setups:
            rcs.append(st["viewer"].close()[0])
    med = lambda xs: float(np.median(xs)) if xs else None
    pct = lambda xs, q: float(np.percentile(xs, q)) if xs else None
    r = lambda xs: None if not xs or any(x is None for x in xs) else round(med(xs), 1)

    def summary(runs):
        fig = {k: [] for k in ("p50", "p99", "paint_p50", "paint_p99", "drawn_p50", "drawn_p99", "fps", "raf_hz",
                               "cpu_ms_per_frame", "p99_unstalled", "stall_ms_per_s", "stall_max_ms")}
        n = 0
        for lat, drawn, f, errors, aa, cpu, raf, cpf, stall in runs:
            if errors:
                print(f"viewer bench: page errors: {errors[:3]}", file=sys.stderr)
            allv = sum(lat.values(), [])
            alld = sum(drawn.values(), [])
            n += len(allv)
            fig["p50"].append(pct(allv, 50)); fig["p99"].append(pct(allv, 99))
            fig["paint_p50"].append(pct(lat["PAINT_STATE"], 50)); fig["paint_p99"].append(pct(lat["PAINT_STATE"], 99))
            fig["drawn_p50"].append(pct(alld, 50)); fig["drawn_p99"].append(pct(alld, 99))
            fig["fps"].append(med(f))
            fig["raf_hz"].append(med(raf))
            fig["cpu_ms_per_frame"].append(cpf)
            fig["p99_unstalled"].append(pct(stall["unstalled"], 99))
            fig["stall_ms_per_s"].append(stall["stall_ms_per_s"])
            fig["stall_max_ms"].append(stall["stall_max_ms"])
        return {k: r(v) for k, v in fig.items()}, n
    main_fig, n = summary(setups[0]["runs"])
    base_fig, _ = summary(setups[1]["runs"])
    cmp_figs = [summary(st["runs"])[0] for st in setups[2:]]
    try:
        load1 = round(__import__("os").getloadavg()[0], 1)
    except OSError:
        load1 = None
    print(json.dumps({"bench": "viewer", "latency_p50_ms": main_fig["p50"], "latency_p99_ms": main_fig["p99"],
                      "latency_p99_unstalled_ms": main_fig["p99_unstalled"],
                      "stall_ms_per_s": main_fig["stall_ms_per_s"], "stall_max_ms": main_fig["stall_max_ms"],
                      "fps": main_fig["fps"], "raf_hz": main_fig["raf_hz"],
                      "browser_cpu_ms_per_frame": main_fig["cpu_ms_per_frame"], "paint_latency_p50_ms": main_fig["paint_p50"],
                      "paint_latency_p99_ms": main_fig["paint_p99"], "drawn_latency_p50_ms": main_fig["drawn_p50"],
                      "drawn_latency_p99_ms": main_fig["drawn_p99"],
                      "faces": len(setups[0]["scene"]["meshes"][0]["faces"]), "samples": n,
                      "baseline_faces": len(setups[1]["scene"]["meshes"][0]["faces"]),
                      "baseline_fps": base_fig["fps"], "baseline_raf_hz": base_fig["raf_hz"],
                      "baseline_browser_cpu_ms_per_frame": base_fig["cpu_ms_per_frame"], "baseline_latency_p50_ms": base_fig["p50"],
                      "baseline_latency_p99_ms": base_fig["p99"],
                      "server_cpu_pct": r([run[5] for run in setups[0]["runs"]]),
                      "server_latency_p50_ms": round(pct(srv, 50), 1) if srv else None,
                      "server_latency_p99_ms": round(pct(srv, 99), 1) if srv else None,
                      "baseline_latency_p99_unstalled_ms": base_fig["p99_unstalled"],
                      **({"compare": [{"query": c, "latency_p50_ms": f["p50"], "latency_p99_ms": f["p99"],
                                       "latency_p99_unstalled_ms": f["p99_unstalled"],
                                       "drawn_latency_p50_ms": f["drawn_p50"], "drawn_latency_p99_ms": f["drawn_p99"],
                                       "fps": f["fps"], "browser_cpu_ms_per_frame": f["cpu_ms_per_frame"]}
                                      for c, f in zip(a.compare + [f"web:{d}" for d in a.compare_web], cmp_figs)]}
                         if a.compare or a.compare_web else {}),
                      "repeats": a.repeats, "viewport": f"{a.width}x{a.height}",
                      "antialias": setups[0]["runs"][-1][4],
                      "renderer": "swiftshader (headless, --disable-gpu)", "loadavg_1min": load1}))
    return 0 if all(rc == 0 for rc in rcs) else 1


if __name__ == "__main__":
    sys.exit(main())
