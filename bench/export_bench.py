"""make bench-export: hhr log export on a drawing-rig-shaped log, and hhr-foxglove live latency.

export: a synthetic log with the drawing rig's channel mix and rates (IMU,
STATE_ROBOT, JOINT_CMD, EE_TARGET at 1 kHz; JOINT_STATE and TRUTH_TIP at
200 Hz; MOCAP_ROBOT, TRUTH_ROBOT at 100 Hz; LINE_PROGRESS, RIG_STATUS; 4.6 k
messages per second of run, so 10 minutes = 2.76 M messages, more than the
issue's 2.4 M), written with lcm's EventLog. The export runs in a child
process (`export()`), whose peak RSS is its own VmHWM; with --baseline, that
revision's export runs alternately in the same way (medians). Alongside, the
stages alone (reading, + decode, + JSON, + the whole converter, each MCAP
writer on the ready output), so the line says where the time goes. Two log
sizes show whether memory grows with the log.

foxglove_live: hhr-foxglove on a private LCM URL, a publisher process sending
STATE_ROBOT at 1 kHz with utime = its CLOCK_REALTIME, and a WebSocket client
(websockets) subscribed as the Foxglove app is; latency = client receive
time - utime. Baselines in the same run, alternating: a bare LCM subscriber
in Python, and with --baseline that revision's hhr-foxglove.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import random
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import lcm
from hhr import msgs

REPO = Path(__file__).resolve().parents[1]
RATES = {"IMU": 1000, "STATE_ROBOT": 1000, "JOINT_CMD": 1000, "EE_TARGET": 1000,
         "JOINT_STATE": 200, "TRUTH_TIP": 200, "MOCAP_ROBOT": 100, "TRUTH_ROBOT": 100}


def make_log(path: Path, seconds: float, seed: int = 1, legacy: bool = False):
    """A drawing-rig-shaped log of ``seconds`` of run; returns the number of messages. ``legacy``: in
    the deprecated types without ``seq`` (state_t, joint_cmd_t, ...: what a revision before issue 18
    can decode; the same fields otherwise)."""
    rnd = random.Random(seed)
    w = lcm.EventLog(str(path), "w", overwrite=True)
    t0 = 1_797_000_000_000_000
    n = 0
    v = "" if legacy else "2"
    imu, st, jc, ee, js, rb, pr, ps = (msgs.imu_t(), getattr(msgs, f"state{v}_t")(), getattr(msgs, f"joint_cmd{v}_t")(),
                                       getattr(msgs, f"ee_target{v}_t")(), getattr(msgs, f"joint_state{v}_t")(),
                                       msgs.rigid_body_t(), getattr(msgs, f"line_progress{v}_t")(),
                                       msgs.process_status_t())
    jc.n = js.n = 5
    rb.body = "ROBOT"
    ps.rig, ps.process, ps.host, ps.reporter, ps.state = "drawing-sim", "eskf", "rig", "eskf", 2
    x = [0.5, 0.1, 0.2]
    for k in range(int(seconds * 1000)):
        u = 1_000_000_000 + k * 1000
        lt = t0 + k * 1000 + rnd.randint(50, 400)
        x = [a + rnd.gauss(0, 1e-4) for a in x]
        q = (math.cos(k * 1e-4), 0.0, math.sin(k * 1e-4), 0.0)
        imu.utime, imu.accel, imu.gyro, imu.seq = u, [rnd.gauss(0, .1), rnd.gauss(0, .1), 9.81 + rnd.gauss(0, .1)], \
            [rnd.gauss(0, .01) for _ in range(3)], k
        w.write_event(lt, "IMU", imu.encode())
        st.utime, st.pos, st.vel, st.quat = u, x, [rnd.gauss(0, .01) for _ in range(3)], q
        st.ang_vel = st.accel_bias = st.gyro_bias = [rnd.gauss(0, .001) for _ in range(3)]
        st.pos_std = st.rot_std = [1e-3, 1e-3, 1e-3]
        st.status = 1
        w.write_event(lt + 150, "STATE_ROBOT", st.encode())
        jc.utime, jc.angle, jc.reachable, jc.tool_on = u, [0.5 + 0.1 * math.sin(k * 1e-3 + i) for i in range(3)] + \
            [0.1, 0.05], True, True
        w.write_event(lt + 300, "JOINT_CMD", jc.encode())
        ee.utime, ee.pos, ee.axis, ee.tool_on = u, [a + 0.1 for a in x], [0.0, 0.0, -1.0], True
        w.write_event(lt + 320, "EE_TARGET", ee.encode())
        n += 4
        if k % 5 == 0:
            js.utime, js.angle, js.vel = u, list(jc.angle), [0.0] * 5
            w.write_event(lt + 200, "JOINT_STATE", js.encode())
            rb.utime = rb.utime_recv = u
            rb.pos, rb.quat, rb.tracked = [a + 0.1 for a in x], q, True
            w.write_event(lt + 210, "TRUTH_TIP", rb.encode())
            n += 2
        if k % 10 == 0:
            rb.utime, rb.utime_recv, rb.pos, rb.frame = u - 13000, u, x, k // 10
            w.write_event(lt + 220, "MOCAP_ROBOT", rb.encode())
            st.utime = u
            w.write_event(lt + 230, "TRUTH_ROBOT", st.encode())
            n += 2
        if k % 1000 == 0:
            ps.utime, ps.uptime_s = u, k / 1000
            w.write_event(lt + 240, "RIG_STATUS", ps.encode())
            pr.utime, pr.line_id, pr.start_completion, pr.n_lines = u, 0, min(1.0, k / 600000), 12
            w.write_event(lt + 250, "LINE_PROGRESS", pr.encode())
            n += 2
    w.close()
    return n


def stage_times(log: Path) -> dict:
    """CPU seconds of the stages alone (CPU, not wall: on a loaded machine wall time is mostly waiting):
    read; read + decode; + JSON; + the whole converter (derived views too); and the MCAP writers
    alone on the converter's ready output (the native one and the mcap package's)."""
    from hhr.foxglove.convert import Converter
    from hhr.foxglove.export import McapSink, native_writer, read_log
    from hhr.foxglove.lcmschema import dumps
    conv = Converter()
    conv._chainer()   # its one-time set-up (config, scipy) is not a stage
    out = {}
    t = time.process_time()
    for _ in read_log(log):
        pass
    out["read_cpu_s"] = time.process_time() - t
    t = time.process_time()
    for _, ch, data, _ in read_log(log):
        conv.decode(ch, data)
    out["read_decode_cpu_s"] = time.process_time() - t
    t = time.process_time()
    types = conv.types
    for _, ch, data, _ in read_log(log):
        m, fp = conv.decode(ch, data)
        if m is not None:
            td = types[fp][1]
            dumps(m if td is None else td(m))
    out["read_decode_json_cpu_s"] = time.process_time() - t
    payloads = []
    t = time.process_time()
    for lt, ch, data, _ in read_log(log):
        for tp, d, pub in conv.convert(ch, data, lt * 1000):
            payloads.append((tp, d, lt * 1000, pub))
    out["read_convert_cpu_s"] = time.process_time() - t
    for kind in ("native", "python"):
        if kind == "native" and native_writer() is None:
            continue
        with tempfile.TemporaryDirectory(prefix="bench-export-w-") as d:
            sink = McapSink(Path(d) / "w.mcap", writer=kind)
            t = time.process_time()
            for tp, dd, lt, pub in payloads:
                sink.write(tp, dd, lt, pub)
            sink.finish()
            out[f"mcap_write_only_{kind}_cpu_s"] = time.process_time() - t
    out["messages_out"] = len(payloads)
    return out


# The export in a child process: peak RSS from its own VmHWM (getrusage's ru_maxrss would include the
# RSS this large parent had when it forked the child, which Linux carries over exec).
EXPORT_CHILD = (
    "import sys,time,json;from pathlib import Path;from hhr.foxglove.export import export;"
    "t=time.perf_counter();c=time.process_time();m=time.thread_time();r=export(Path(sys.argv[1]),Path(sys.argv[2]));"
    "w=time.perf_counter()-t;c=time.process_time()-c;m=time.thread_time()-m;"
    "hwm=[l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1];"
    "print(json.dumps({'wall':w,'cpu':c,'main_cpu':m,'rss_mb':int(hwm)/1024,'out':r.messages_out}))")
# main_cpu: the export's own (Python) thread; cpu also counts the MCAP writer's thread (zstd), which
# on two free cores runs beside it


def build_baseline_mcap(baseline: Path) -> Path | None:
    """The baseline revision's own hhr_mcap (its crate built with cargo, installed into a folder for
    its PYTHONPATH), so it is not timed with today's writer; None if it has no crate (or no cargo)."""
    crate = baseline / "rust_modules" / "hhr_mcap"
    site = baseline / ".bench-site"
    if not crate.is_dir():
        return None
    if (site / "hhr_mcap").is_dir():
        return site
    import shutil
    if shutil.which("cargo") is None:
        print(f"bench-export: no cargo: {baseline} runs with today's hhr_mcap", file=sys.stderr)
        return None
    env = dict(os.environ, CARGO_TARGET_DIR=str(REPO / "build" / "cargo"))   # dependencies shared with today's
    wheels = baseline / ".bench-wheels"
    subprocess.run([str(REPO / ".venv/bin/maturin"), "build", "--release", "--locked", "-q", "-o", str(wheels),
                    "--interpreter", sys.executable], cwd=crate, env=env, check=True, stdout=sys.stderr)
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site),
                    *map(str, wheels.glob("*.whl"))], check=True, stdout=sys.stderr)
    return site


EXPORT_CPU_PER_RUN_S = 0.75   # CPU s per second of rig log: make_log + stage_times + the export


def run_export(log: Path, out: Path, baseline: Path | None = None) -> dict:
    """wall s, CPU s, peak RSS MB, messages out of `export` in a child process: today's code, or
    ``baseline``'s (a checkout of another revision: its py_modules first on the path, this build's
    generated message bindings)."""
    env = dict(os.environ)
    if baseline is not None:
        site = build_baseline_mcap(baseline)
        env["PYTHONPATH"] = str(baseline / "py_modules") + (f":{site}" if site else "")
        env["HHR_LCMTYPES_DIR"] = str(REPO / "build" / "lcmtypes" / "hhr")
    p = subprocess.run([sys.executable, "-c", EXPORT_CHILD, str(log), str(out)], capture_output=True, text=True,
                       env=env, cwd=baseline or REPO)
    if p.returncode != 0:
        raise RuntimeError(f"export {'(baseline) ' if baseline else ''}failed: {p.stderr[-2000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def bench_export(seconds_list, repeats, baselines: list[Path] | None = None, baseline_revs: list[str] | None = None,
                 baseline_max_s: float = 60, stages_max_s: float = 60, legacy: bool = False):
    """One line per log length: today's export (medians of ``repeats``), alternating with each
    baseline revision's on logs up to ``baseline_max_s`` of run."""
    med = statistics.median
    baselines = baselines or []
    revs = list(baseline_revs or []) + [str(b) for b in baselines[len(baseline_revs or []):]]
    with tempfile.TemporaryDirectory(prefix="bench-export-") as d:
        for seconds in seconds_list:
            log = Path(d) / f"drawing-{seconds:g}s.lcmlog"
            t0 = time.monotonic()
            n = make_log(log, seconds, legacy=legacy)
            mb = log.stat().st_size / 1e6
            print(f"bench-export: {seconds:g} s log: {n} messages, {mb:.0f} MB, made in "
                  f"{time.monotonic() - t0:.0f} s", file=sys.stderr, flush=True)
            use_base = bool(baselines) and seconds <= baseline_max_s
            kinds = ["today"] + ([f"baseline{i}" for i in range(len(baselines))] if use_base else [])
            runs: dict[str, list] = {k: [] for k in kinds}
            for r in range(repeats):
                for kind in (kinds if r % 2 == 0 else kinds[::-1]):
                    base = None if kind == "today" else baselines[int(kind[8:])]
                    res = run_export(log, Path(d) / f"out-{kind}.mcap", base)
                    runs[kind].append(res)
                    name = kind if base is None else f"baseline {revs[int(kind[8:])]}"
                    print(f"bench-export: {seconds:g} s log, {name}: {res['wall']:.1f} s wall, {res['cpu']:.1f} s CPU "
                          f"({res.get('main_cpu', float('nan')):.1f} s main thread), {res['rss_mb']:.0f} MB",
                          file=sys.stderr, flush=True)
            today = runs["today"]
            ex, cpu, main = (med(x[k] for x in today) for k in ("wall", "cpu", "main_cpu"))
            line = {"bench": "export", "log_mb": round(mb, 1), "messages": n, "run_s": seconds,
                    "log_types": "legacy (no seq)" if legacy else "current",
                    "export_s": round(ex, 2), "export_cpu_s": round(cpu, 2), "export_main_thread_cpu_s": round(main, 2),
                    "msgs_per_s": round(n / ex), "msgs_per_cpu_s": round(n / cpu),
                    "msgs_per_main_thread_cpu_s": round(n / main),
                    "peak_rss_mb": round(max(x["rss_mb"] for x in today), 1),
                    "messages_out": today[0]["out"],
                    "mcap_mb": round((Path(d) / "out-today.mcap").stat().st_size / 1e6, 1)}
            bl = []
            for i, kind in enumerate(kinds[1:]):
                base = runs[kind]
                bex, bcpu = med(x["wall"] for x in base), med(x["cpu"] for x in base)
                bl.append({"rev": revs[i], "export_s": round(bex, 2), "export_cpu_s": round(bcpu, 2),
                           "msgs_per_s": round(n / bex), "msgs_per_cpu_s": round(n / bcpu),
                           "peak_rss_mb": round(max(x["rss_mb"] for x in base), 1), "messages_out": base[0]["out"],
                           "speedup_wall": round(bex / ex, 2), "speedup_cpu": round(bcpu / cpu, 2)})
            if bl:
                b0 = bl[0]
                line.update({"baseline_rev": b0["rev"], "baseline_export_s": b0["export_s"],
                             "baseline_export_cpu_s": b0["export_cpu_s"], "baseline_msgs_per_s": b0["msgs_per_s"],
                             "baseline_msgs_per_cpu_s": b0["msgs_per_cpu_s"],
                             "baseline_peak_rss_mb": b0["peak_rss_mb"], "baseline_messages_out": b0["messages_out"],
                             "speedup_wall": b0["speedup_wall"], "speedup_cpu": b0["speedup_cpu"], "baselines": bl})
            if seconds <= stages_max_s:
                st = stage_times(log)
                line.update({k: (round(v, 2) if isinstance(v, float) else v) for k, v in st.items()
                             if k != "messages_out"})
            line.update({"load_1min": round(os.getloadavg()[0], 1), "repeats": repeats})
            print(json.dumps(line), flush=True)
            log.unlink()


PUB = r"""
import lcm, sys, time
from hhr import msgs
lc = lcm.LCM(sys.argv[1]); n = int(sys.argv[2]); rate = float(sys.argv[3])
m = msgs.state2_t(); m.quat = (1.0, 0.0, 0.0, 0.0); m.status = 1
time.sleep(float(sys.argv[4]))
t0 = time.monotonic()
for i in range(n):
    m.utime = time.time_ns() // 1000
    m.pos = (0.1 * i, 0.0, 0.0)
    lc.publish("STATE_ROBOT", m.encode())
    d = t0 + (i + 1) / rate - time.monotonic()
    if d > 0:
        time.sleep(d)
"""


def pct(xs, p):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(p / 100 * (len(xs) - 1))))]


async def ws_latency(url, n_expected, timeout_s):
    import websockets
    lat, t_first, t_last = [], None, None
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None, ping_interval=None) as ws:
        sid = advertised = None
        subs = 0
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and len(lat) < n_expected:
            try:
                m = await asyncio.wait_for(ws.recv(), 2)
            except TimeoutError:
                if lat:
                    break
                continue
            if isinstance(m, str):
                d = json.loads(m)
                if d["op"] == "advertise":
                    for c in d["channels"]:
                        if c["topic"] == "STATE_ROBOT":
                            advertised = c["id"]
                elif d["op"] == "unadvertise" and sid in d.get("channelIds", []):
                    sid = advertised = None
                elif d["op"] == "status" and d.get("level", 0) >= 2 and not lat:
                    print(f"bench-export: server says {d['message']!r}; subscribing again", file=sys.stderr)
                    sid = None     # e.g. the channel was re-advertised under a new id: subscribe to that one
                if sid is None and advertised is not None:
                    sid = advertised
                    subs += 1
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": subs, "channelId": sid}]}))
            elif m[0] == 1 and struct.unpack_from("<I", m, 1)[0] == subs:
                now = time.time_ns() // 1000
                u = json.loads(m[13:])["utime"]
                lat.append((now - u) / 1000)
                t_first = t_first or time.monotonic()
                t_last = time.monotonic()
    return lat, (len(lat) - 1) / (t_last - t_first) if lat and t_last > t_first else 0.0


def lcm_latency(url, n_expected, timeout_s):
    lc = lcm.LCM(url)
    lat = []
    ts = []

    def on(ch, data):
        now = time.time_ns() // 1000
        lat.append((now - msgs.state2_t.decode(data).utime) / 1000)
        ts.append(time.monotonic())
    lc.subscribe("STATE_ROBOT", on).set_queue_capacity(10000)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and len(lat) < n_expected:
        lc.handle_timeout(200)
        if ts and time.monotonic() - ts[-1] > 2:
            break
    return lat, (len(lat) - 1) / (ts[-1] - ts[0]) if len(ts) > 1 else 0.0


def sched(pid: int | str = "self") -> tuple[float, float]:
    """(CPU ms, ms waiting on a run queue) summed over a process's threads (/proc/PID/task/*/schedstat:
    the kernel's own count of time runnable but not running, i.e. waiting for a CPU)."""
    cpu = wait = 0
    base = Path(f"/proc/{pid}/task")
    for t in base.iterdir() if base.exists() else []:
        try:
            a, b, _ = (t / "schedstat").read_text().split()
        except (OSError, ValueError):
            continue
        cpu += int(a)
        wait += int(b)
    return cpu / 1e6, wait / 1e6


def start_server(url: str, baseline: Path | None = None, own_session: bool = True):
    """hhr-foxglove (today's, or ``baseline``'s) on ``url``; (process, ws URL) once it serves.
    ``own_session``: in a session of its own, as the rig runner starts every process
    (hhr.rig.runner: start_new_session); with the kernel's autogroup scheduling
    (/proc/sys/kernel/sched_autogroup_enabled) CFS shares the CPUs between sessions first, so a
    server in the bench's session competes with the bench's own client for that session's share."""
    env = dict(os.environ)
    if baseline is not None:
        env["PYTHONPATH"] = str(baseline / "py_modules")
        env["HHR_LCMTYPES_DIR"] = str(REPO / "build" / "lcmtypes" / "hhr")
    srv = subprocess.Popen([sys.executable, "-m", "hhr.foxglove.live", "--port", "0", "--lcm-url", url],
                           stdout=subprocess.PIPE, text=True, env=env, cwd=baseline or REPO,
                           start_new_session=own_session)
    line = srv.stdout.readline()
    if "serving " not in line:
        srv.kill()
        raise RuntimeError(f"hhr-foxglove did not start: {line!r}")
    return srv, line.split("serving ", 1)[1].split(" on ")[0]


def bench_live(seconds, port, baseline: Path | None = None, baseline_rev: str = "", repeats: int = 2):
    """Alternating runs of: a bare LCM subscriber in Python, today's hhr-foxglove and (with
    ``baseline``) that revision's, each server started for its run only (an idle one would still
    take every message off the bus)."""
    url = f"udpm://239.255.76.67:{port}?ttl=0&recv_buf_size=4194304"
    n = int(seconds * 1000)
    # foxglove_ws: the server (and the publisher) each in a session of its own, as on a rig;
    # foxglove_ws_bench_session: all in the bench's session (how this bench ran before 21 Dec 17:30)
    kinds = ["lcm_python", "foxglove_ws", "foxglove_ws_bench_session"] + (
        ["foxglove_ws_baseline"] if baseline is not None else [])
    results: dict[str, list] = {}
    for r in range(repeats):
        for kind in (kinds if r % 2 == 0 else kinds[::-1]):
            srv = None
            try:
                own = kind != "foxglove_ws_bench_session"
                if kind != "lcm_python":
                    srv, ws_url = start_server(url, baseline if kind == "foxglove_ws_baseline" else None, own)
                pub = subprocess.Popen([sys.executable, "-c", PUB, url, str(n), "1000", "1.5"], start_new_session=own)
                s0, c0, t0 = sched(srv.pid) if srv else (0.0, 0.0), sched(), time.monotonic()
                if kind == "lcm_python":
                    lat, rate = lcm_latency(url, n, seconds + 60)
                else:
                    lat, rate = asyncio.run(ws_latency(ws_url, n, seconds + 60))
                s1, c1, t1 = sched(srv.pid) if srv else (0.0, 0.0), sched(), time.monotonic()
                pub.wait()
            finally:
                if srv is not None:
                    srv.terminate()
                    srv.wait(20)
            el = max(t1 - t0, 1e-9)
            st = {"server_cpu_ms_per_s": (s1[0] - s0[0]) / el, "server_runq_wait_ms_per_s": (s1[1] - s0[1]) / el,
                  "client_cpu_ms_per_s": (c1[0] - c0[0]) / el, "client_runq_wait_ms_per_s": (c1[1] - c0[1]) / el}
            results.setdefault(kind, []).append((lat, rate, st))
            print(f"bench-export: live {kind}: {len(lat)}/{n} received, p99 "
                  f"{pct(lat[100:], 99) if len(lat) > 100 else float('nan'):.1f} ms", file=sys.stderr, flush=True)
    out = {}
    for kind, runs in results.items():
        lat = [x for r in runs for x in r[0][100:]]   # skip the first 100 of each run (subscription settling)
        out[kind] = {"p50_ms": round(pct(lat, 50), 2), "p99_ms": round(pct(lat, 99), 2),
                     "p99_ms_per_run": [round(pct(r[0][100:], 99), 1) if len(r[0]) > 100 else None for r in runs],
                     "rate_hz": round(statistics.median(r[1] for r in runs), 1),
                     "received": sum(len(r[0]) for r in runs), "sent": n * len(runs),
                     # medians over the runs: what the process ran, and how long it waited for a CPU
                     **{k: round(statistics.median(r[2][k] for r in runs), 1) for k in runs[0][2]
                        if kind != "lcm_python" or not k.startswith("server")}}
    line = {"bench": "foxglove_live", **out["foxglove_ws"], "bench_session": out["foxglove_ws_bench_session"],
            "baseline_lcm_python": out["lcm_python"]}
    if baseline is not None:
        line["baseline_rev"] = baseline_rev
        line["baseline_foxglove_ws"] = out["foxglove_ws_baseline"]
    line.update({"sched": "fifo" if os.sched_getscheduler(0) == os.SCHED_FIFO else "other",
                 "load_1min": round(os.getloadavg()[0], 1), "repeats": repeats})
    print(json.dumps(line), flush=True)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, nargs="+", default=[20, 60],
                   help="run lengths of the synthetic logs (s of rig time; 600 = the issue's 10-minute log)")
    p.add_argument("--repeats", type=int, default=3, help="exports per log (medians; alternating with the baseline)")
    p.add_argument("--baseline", type=Path, action="append", default=[], metavar="DIR",
                   help="a checkout of another revision (bench/export.sh makes one for each BASELINE_REV) whose "
                        "export is timed alternately with today's; repeatable (the live part uses the first)")
    p.add_argument("--baseline-rev", action="append", default=[], help="each --baseline's name for the output line")
    p.add_argument("--baseline-max-seconds", type=float, default=60,
                   help="time the baseline on logs up to this run length only (default 60)")
    p.add_argument("--legacy-types", action="store_true",
                   help="write the bench log in the deprecated seq-less types (state_t, ...), which a baseline "
                        "from before issue 18 (e.g. 7ffcc4e) can decode; with the current types it counts "
                        "every message as undecoded and looks fast")
    p.add_argument("--live-seconds", type=float, default=10)
    p.add_argument("--live-repeats", type=int, default=2, help="runs of each live case (alternating)")
    p.add_argument("--port", type=int, default=int(os.environ.get("HHR_TEST_PORT_BASE", "21000")) + 150)
    p.add_argument("--only", choices=["export", "live"])
    p.add_argument("--rt", action="store_true",
                   help="live part as SCHED_FIFO 10 (this process, so the server, publisher and client all are): "
                        "what the code does when the loaded machine lets it run")
    a = p.parse_args(argv)
    # the work: writing each log, its stages alone and its export (CPU per second of rig time,
    # measured 21 Dec: 12 k messages per CPU-s, 4 600 messages per rig second), then four live
    # runs of live_seconds at 1 kHz beside a server start
    from hhr.benchtime import Plan, cpu_slowdown
    slow, why = cpu_slowdown()
    # with a baseline, its export (up to --baseline-max-seconds of log) and its live server run too
    steps = [] if a.only == "live" else [
        (f"export of a {x:g} s log", x * EXPORT_CPU_PER_RUN_S * a.repeats * slow
         * (1 + len(a.baseline) if x <= a.baseline_max_seconds else 1)) for x in a.seconds]
    if a.only != "export":
        steps.append(("live", a.live_repeats * (4 if a.baseline else 3) * (a.live_seconds + 1.5 + 2.0) + 5.0))
    plan = Plan("export", steps, f"~{EXPORT_CPU_PER_RUN_S:g} CPU-s per second of log (write, stages, export) "
                f"x {a.repeats} repeat(s), {why}" + ("" if a.only == "export" else
                                                     f"; live: {a.live_repeats * (4 if a.baseline else 3)} runs of {a.live_seconds:g} s"),
                quick="bench/run export --seconds 10 --live-seconds 3" if max(a.seconds) > 10 else "").start()
    if a.only != "live":
        for x in a.seconds:
            bench_export([x], a.repeats, a.baseline, a.baseline_rev, a.baseline_max_seconds, legacy=a.legacy_types)
            plan.done()
    if a.only != "export":
        if a.rt:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        b0 = a.baseline[0] if a.baseline else None
        bench_live(a.live_seconds, a.port, b0, (a.baseline_rev or [str(b0 or "")])[0], a.live_repeats)
        plan.done()


if __name__ == "__main__":
    main()
