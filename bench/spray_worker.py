"""One side of bench/spray's same-run comparison: times planner decisions on request.

Run with PYTHONPATH=<a checkout>/py_modules so ``hhr`` is that revision's code; reads
one JSON request per line on stdin, answers one JSON line on stdout:

  {"cmd": "setup", "n": 32, "overrides": ["planner.k=v", ...]}  -> {"hhr": path of the hhr imported}
  {"cmd": "decide", "k": 3}  -> {"cpu_ms": .., "wall_ms": .., "levels": [..], "parts_ms": {..}}

Uses only what revision 9b9eec0 already had (planner.decide, scenarios, EmbreeCaster),
so any later revision can be the baseline. CPU time is the process's, every thread of it
(time.process_time): a revision whose BLAS runs a product on worker threads (9b9eec0 did, with
OpenBLAS's default of one thread per core) does part of a decision off the main thread, which the
main thread's own time (thread_ms, also given) misses.
"""
import dataclasses
import json
import sys
import time


def configs(overrides):
    """PlannerConfig and Nozzle with ``planner.key=value`` / ``nozzle.key=value`` overrides
    (the defaults = config/spray.toml), from whichever revision's ``hhr`` is imported;
    bench/spray_bench.py uses it for today's tree too."""
    from hhr.config import parse_override
    from hhr.spray import planner as P
    from hhr.spray.spray import Nozzle
    cfg, noz = P.PlannerConfig(), Nozzle()
    for ov in overrides:
        (section, key), value = parse_override(ov)
        if section == "planner":
            cfg = dataclasses.replace(cfg, **{key: value})
        elif section == "nozzle":
            noz = dataclasses.replace(noz, **{key: value})
        else:
            raise SystemExit(f"spray bench: --set {ov}: only planner.* and nozzle.* keys")
    cfg.validate()
    noz.validate()
    return cfg, noz


def main():
    import hhr
    from hhr.spray import planner as P
    from hhr.spray import scenarios as S
    from hhr.spray.raycast import EmbreeCaster
    state = {}
    for line in sys.stdin:
        req = json.loads(line)
        if req["cmd"] == "setup":
            cfg, noz = configs(req.get("overrides", []))
            base = S.plate()
            state.update(cfg=cfg, noz=noz, base=base, caster=EmbreeCaster(base), n=req["n"], scen={})
            out = {"hhr": hhr.__file__}
        elif req["cmd"] == "decide":
            k = req["k"]
            if k not in state["scen"]:
                state["scen"][k] = S.scenario(k, state["n"], target=state["base"])
            t, snap, paint = state["scen"][k]
            c0, h0, w0 = time.process_time(), time.thread_time(), time.perf_counter()
            d = P.decide(t, paint.copy(), snap, state["cfg"], state["noz"], state["caster"])
            c1, h1, w1 = time.process_time(), time.thread_time(), time.perf_counter()
            out = {"cpu_ms": (c1 - c0) * 1e3, "thread_ms": (h1 - h0) * 1e3, "wall_ms": (w1 - w0) * 1e3, "levels": [int(x) for x in d.levels],
                   "parts_ms": {k: round(v, 4) for k, v in d.timing_ms.items()}}
        else:
            out = {"error": f"unknown cmd {req['cmd']!r}"}
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
