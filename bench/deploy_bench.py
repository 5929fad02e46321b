"""make bench-deploy: a rig on the real procman across two hosts (network
namespaces robot and desk joined by veth pairs to a bridge, hhr.rig.netns as the tests use it;
the real procman by hhr.rig.procman).

Hop: one LCM message's one-way time (round trip / 2, an echo republishing it;
both Python): "loopback" between two processes of one host with LCM on lo, as
one laptop runs a rig (namespace solo); "veth" from the robot namespace to an
echo in desk (robot -> bridge -> desk). Alternating in rounds in the same run;
p50/p99 over all rounds.

Rig: procman/drawing-lab.procman under a real deputy in each namespace and the
sheriff on desk. start_s: from starting the sheriff until IMU, STATE_ROBOT and
JOINT_CMD all reach the desk. Then `hhr bus stats` on desk for --seconds: rates
(messages over wall time) and lost = the bus-time gaps (missing) of IMU,
STATE_ROBOT and JOINT_CMD as the desk's logger side hears them. Then the link
between them down for 2 s; partition_recover_s: from the link's return until
the planner's EE_TARGET reaches the robot again and the robot's STATE_ROBOT
reaches the desk again (the later of the two). Root only.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from hhr import REPO_ROOT as REPO
from hhr.process import stop_children
from hhr.rig import netns
from hhr.rig.procman import (PROCMAN_BIN, ProcmanMissing, kill_leftovers, procman_bin, rig_env, start_sheriff,
                             stop_sheriff)


def hop_probe_code(url, tag, n, out):
    """Code run inside the robot namespace: n pings to PING_<tag>, one-way us to out."""
    return f"""
import lcm, struct, time, json
lc = lcm.LCM({url!r}); got = {{}}
def on(ch, data):
    k, t0 = struct.unpack('>qq', data[:16]); got[k] = (time.perf_counter_ns() - t0) / 2e3
lc.subscribe('PONG_{tag}', on)
for k in range({n}):
    lc.publish('PING_{tag}', struct.pack('>qq', k, time.perf_counter_ns()) + bytes(48))
    t_end = time.monotonic() + 0.2
    while k not in got and time.monotonic() < t_end:
        lc.handle_timeout(20)
    time.sleep(0.002)
open({out!r}, 'w').write(json.dumps(list(got.values())))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0, help="rig measurement window (default 60)")
    ap.add_argument("--rounds", type=int, default=6, help="alternating hop rounds (default 6)")
    ap.add_argument("--pings", type=int, default=300, help="pings per round (default 300)")
    ap.add_argument("--port", type=int, default=int(os.environ.get("HHR_BENCH_PORT", "24700")))
    args = ap.parse_args()
    why = netns.why_not()
    if why:
        print(f"bench deploy: {why}", file=sys.stderr)
        return 2
    try:
        procman_bin()
    except ProcmanMissing as e:
        print(f"bench deploy: {e}", file=sys.stderr)
        return 2
    from hhr.benchtime import Plan
    # a hop probe: a Python start (~2 s here) + pings 2 ms apart; the rig: its start (up to
    # ~20 s across the namespaces), 2 s settle, the window, the 2 s partition and recovery, stop
    probe_s = 2.0 + args.pings * 0.003
    plan = Plan("deploy", [("hop latency", 1.5 + args.rounds * 2 * probe_s),
                           ("rig across two hosts", 20.0 + 2.0 + args.seconds + 2.0 + 5.0 + 10.0)],
                f"{args.rounds} x 2 hop probes of {args.pings} pings, ~{probe_s:.0f} s each; the rig for "
                f"{args.seconds:g} s + ~40 s start, partition and stop",
                quick="bench/run deploy --seconds 10 --rounds 2" if args.seconds > 10 else "").start()
    url = f"udpm://239.255.76.67:{args.port}?ttl=1&recv_buf_size=4194304"
    lab = netns.Lab(f"hhrb{os.getpid() % 100000}", net=78, solo=True).up()
    work = Path(os.environ.get("TMPDIR", "/tmp")) / f"hhr-bench-deploy-{os.getpid()}"
    work.mkdir(parents=True)
    procs = []

    def spawn(host, argv, log=None, **env_extra):
        env = rig_env(url, work / host, **env_extra)
        (work / host).mkdir(exist_ok=True)
        out = open(log, "a") if log else subprocess.DEVNULL
        p = subprocess.Popen(lab.argv(host, argv), cwd=REPO, env=env, stdout=out, stderr=subprocess.STDOUT,
                             start_new_session=True)
        procs.append(p)
        return p

    try:
        # --- hop latency, loopback vs veth, alternating
        spawn("solo", [sys.executable, "-m", "hhr.rig.lcm_echo", "L", url])
        spawn("desk", [sys.executable, "-m", "hhr.rig.lcm_echo", "V", url])
        time.sleep(1.5)
        hops = {"loopback": [], "veth": []}
        sent = {"loopback": 0, "veth": 0}
        recv = {"loopback": 0, "veth": 0}
        for r in range(args.rounds):
            for hop, tag in (("loopback", "L"), ("veth", "V")) if r % 2 == 0 else (("veth", "V"), ("loopback", "L")):
                out = work / f"hop-{hop}-{r}.json"
                subprocess.run(lab.argv("solo" if hop == "loopback" else "robot",
                                        [sys.executable, "-c", hop_probe_code(url, tag, args.pings, str(out))]),
                               cwd=REPO, env=rig_env(url, work), check=True, timeout=120)
                got = json.loads(out.read_text())
                sent[hop] += args.pings
                recv[hop] += len(got)
                hops[hop] += got[10:]   # the first pings warm the path
        for hop, us in hops.items():
            a = np.asarray(us)
            print(json.dumps({"bench": "deploy", "hop": hop, "p50_us": round(float(np.percentile(a, 50)), 1),
                              "p99_us": round(float(np.percentile(a, 99)), 1), "n": int(a.size),
                              "lost": sent[hop] - recv[hop]}), flush=True)
        stop_children(procs)
        procs.clear()
        plan.done()

        # --- the rig across the two hosts
        mon = {h: work / f"mon-{h}.jsonl" for h in lab.hosts}
        for h in lab.hosts:
            spawn(h, [sys.executable, "-m", "hhr.rig.lab_monitor", str(mon[h]), url, "0.02"])
        for h in lab.hosts:
            spawn(h, [str(PROCMAN_BIN / "procman-deputy"), "-i", h, "-u", url], log=work / f"deputy-{h}.log",
                  HHR_SIM_SPEED="1")
        time.sleep(1.0)   # the deputies' discovery (500 ms)

        def last(h):
            if not mon[h].exists():
                return {"counts": {}, "last": {}}
            for line in reversed(mon[h].read_text().splitlines()):
                try:
                    return json.loads(line)
                except ValueError:
                    continue
            return {"counts": {}, "last": {}}

        t0 = time.monotonic()
        sheriff = start_sheriff(REPO / "procman" / "drawing-lab.procman", rig_env(url, work / "desk"),
                                lone_ranger=False, log=work / "sheriff.log", netns=lab.ns["desk"])
        need = ("IMU", "STATE_ROBOT", "JOINT_CMD")
        start_s = None
        while time.monotonic() - t0 < 120:
            c = last("desk")["counts"]
            if all(c.get(ch, 0) > 0 for ch in need):
                start_s = time.monotonic() - t0
                break
            time.sleep(0.02)
        time.sleep(2.0)   # settle
        stats_out = work / "desk-stats.json"
        subprocess.run(lab.argv("desk", [sys.executable, "-m", "hhr.cli", "bus", "stats", "--for", str(args.seconds),
                                         "--json", "--out", str(stats_out), "--lcm-url", url]),
                       cwd=REPO, env=rig_env(url, work / "desk"), stdout=subprocess.DEVNULL, check=True,
                       timeout=args.seconds + 120)
        ch = json.loads(stats_out.read_text())["channels"]

        def rate(name):
            c = ch.get(name, {})
            return round(c.get("count", 0) / max(c.get("log_span_s", 0) or 1e-9, 1e-9), 1) if c else 0.0
        # a channel whose type carries no sequence number says nothing about loss: null, not 0
        missing = {n: ch.get(n, {}).get("missing") for n in need}
        lost = sum(int(v) for v in missing.values() if v is not None)
        loss_unknown = sorted(n for n, v in missing.items() if v is None)
        # --- 2 s partition, then how long until both directions flow again
        lab.link("desk", False)
        time.sleep(2.0)
        t_up = time.time()
        lab.link("desk", True)
        rec = None
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            r, d = last("robot")["last"], last("desk")["last"]
            if r.get("EE_TARGET", 0) > t_up and d.get("STATE_ROBOT", 0) > t_up:
                # the first message after the return: its arrival time, from the monitors
                rec = max(r["EE_TARGET"], d["STATE_ROBOT"]) - t_up
                break
            time.sleep(0.02)
        print(json.dumps({"bench": "deploy", "rig": "drawing-sim", "config": "drawing-lab", "hosts": 2,
                          "start_s": None if start_s is None else round(start_s, 2),
                          "imu_hz": rate("IMU"), "state_hz": rate("STATE_ROBOT"), "joint_cmd_hz": rate("JOINT_CMD"),
                          "imu_bus_hz": round(ch.get("IMU", {}).get("bus_rate_hz", 0.0), 1),
                          "sim_realtime": round(rate("IMU") / max(ch.get("IMU", {}).get("bus_rate_hz", 0.0), 1e-9), 3),
                          "lost": lost, "loss_unknown_no_seq": loss_unknown, "partition_recover_s": None if rec is None else round(rec, 3),
                          "seconds": args.seconds}), flush=True)
        stop_sheriff(sheriff, url)
        plan.done()
    finally:
        stop_children(procs, wait_s=30)
        kill_leftovers(url)
        lab.down()
    return 0


if __name__ == "__main__":
    sys.exit(main())
