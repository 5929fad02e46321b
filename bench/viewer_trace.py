"""Where the viewer page's time goes: a Chromium trace (Playwright's tracing, the
DevTools timeline categories) summarised per thread and per kind of task.

`python bench/viewer_bench.py --trace DIR` records one trace per setup into DIR
(load it in chrome://tracing or Perfetto for the details) and prints this summary
on stderr: busy ms per second of each thread (renderer main, compositor, GPU
main, viz), the top task kinds on the renderer's main thread, and the frames the
display compositor drew per second (what a person sees, whatever the page thinks).
"""
from __future__ import annotations

import json
from collections import Counter, defaultdict

CATEGORIES = ("toplevel,blink,devtools.timeline,disabled-by-default-devtools.timeline,"
              "gpu,viz,cc,benchmark,disabled-by-default-devtools.timeline.frame")


def summarise(path: str) -> dict:
    with open(path) as f:
        data = json.load(f)
    ev = data["traceEvents"] if isinstance(data, dict) else data
    names = {}
    pnames = {}
    for e in ev:
        if e.get("ph") == "M" and e.get("name") == "thread_name":
            names[(e["pid"], e["tid"])] = e["args"]["name"]
        if e.get("ph") == "M" and e.get("name") == "process_name":
            pnames[e["pid"]] = e["args"]["name"]
    xs = [e for e in ev if e.get("ph") == "X" and "dur" in e]
    if not xs:
        return {}
    t0, t1 = min(e["ts"] for e in xs), max(e["ts"] + e["dur"] for e in xs)
    span_s = max(1e-6, (t1 - t0) / 1e6)
    busy = Counter()
    main_kinds = Counter()
    swaps = 0
    by_thread = defaultdict(list)
    for e in xs:
        by_thread[(e["pid"], e["tid"])].append(e)
    for key, es in by_thread.items():
        tname = f"{pnames.get(key[0], key[0])}/{names.get(key, key[1])}"
        es.sort(key=lambda e: (e["ts"], -e["dur"]))
        end = -1
        for e in es:          # top-level events only: not inside an earlier one
            if e["ts"] >= end:
                busy[tname] += e["dur"] / 1000
                end = e["ts"] + e["dur"]
        if names.get(key) == "CrRendererMain":
            for e in es:
                if e["name"] in ("FunctionCall", "FireAnimationFrame", "EventDispatch", "v8.callFunction",
                                 "Paint", "UpdateLayerTree", "Layout", "MinorGC", "MajorGC", "V8.GC_SCAVENGER",
                                 "ProxyMain::BeginMainFrame", "Commit", "HandlePostMessage"):
                    main_kinds[e["name"]] += e["dur"] / 1000
        for e in es:
            if e["name"] in ("Display::DrawAndSwap", "DisplayScheduler::DrawAndSwap"):
                swaps += 1
    return {"span_s": round(span_s, 2),
            "busy_ms_per_s": {k: round(v / span_s, 1) for k, v in busy.most_common(8)},
            "renderer_main_ms_per_s": {k: round(v / span_s, 1) for k, v in main_kinds.most_common(10)},
            "display_frames_per_s": round(swaps / span_s, 1)}
