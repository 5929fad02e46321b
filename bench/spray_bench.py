"""The spray planner benchmark (thesis ch. 6.3.1, table 6.1, fig. 6.4).

32 scenarios (bench/ scenario generator: hhr.spray.scenarios), horizon 7 x 0.1 s,
3 speed levels per layer (3^7 = 2187 paths in the tree), 1 cm gantry quanta.
Every path of the tree is simulated in full (exhaustive evaluator); each
method's path gets a rank = the fraction of paths scoring strictly better
(0 = best). decision_ms is the median over scenarios of the median over
repeats of one decision: for the planner density map + graph + solve +
first-segment simulation (+ face selection), for greedy its path generation.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np

from hhr.spray import planner as P
from hhr.spray import scenarios as S
from hhr.spray.raycast import CgalCaster, EmbreeCaster
from hhr.spray.spray import Nozzle, spray_directions


def median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.thread_time()     # CPU time on this core (the machine is shared)
        out = fn()
        ts.append(time.thread_time() - t0)
    return float(np.median(ts)) * 1e3, out


def configs(overrides):
    """PlannerConfig and Nozzle with ``planner.key=value`` / ``nozzle.key=value`` overrides."""
    from hhr.config import parse_override
    cfg, noz = P.PlannerConfig(), Nozzle()   # the bench's settings are the defaults (= config/spray.toml)
    for ov in overrides:
        (section, key), value = parse_override(ov)
        if section == "planner":
            cfg = dataclasses.replace(cfg, **{key: value})
        elif section == "nozzle":
            noz = dataclasses.replace(noz, **{key: value})
        else:
            raise SystemExit(f"spray_bench: --set {ov}: only planner.* and nozzle.* keys")
    cfg.validate()
    noz.validate()
    return cfg, noz


def methods(n_scen: int, repeats: int, quick: bool, overrides=()):
    cfg, noz = configs(overrides)
    base = S.plate()
    caster = EmbreeCaster(base)
    ks = sorted(set(np.linspace(0, 31, n_scen).round().astype(int).tolist()))
    res = {"planner": ([], []), "greedy": ([], [])}
    n_paths = []
    for k in ks:
        t, snap, paint = S.scenario(k, 32, target=base)
        ms, d = median_time(lambda: P.decide(t, paint.copy(), snap, cfg, noz, caster), repeats)
        scene = P.prepare(t, snap, cfg, noz, caster)           # every face's line of sight, for the baselines
        j0, m0 = P.start_state(snap, cfg)
        pp = paint[scene.idx]
        scores = P.exhaustive_scores(scene, pp, snap, j0, m0, cfg, noz)
        n_paths.append(len(scores))

        def greedy():
            sc = P.prepare(t, snap, cfg, noz, caster)
            return P.greedy_path(sc, paint[sc.idx], snap, j0, m0, cfg, noz)
        gms, (glev, _) = median_time(greedy, max(1, repeats // 3))
        rp, rg = P.rank_fraction(scores, d.levels), P.rank_fraction(scores, glev)
        res["planner"][0].append(rp)
        res["planner"][1].append(ms)
        res["greedy"][0].append(rg)
        res["greedy"][1].append(gms)
        print(f"scenario {k:2d}: paths {len(scores)} planner rank {rp:.3f} ({ms:.2f} ms) "
              f"greedy rank {rg:.3f} ({gms:.1f} ms)", file=sys.stderr)
    for name, (ranks, times) in res.items():
        r = np.array(ranks)
        print(json.dumps({"bench": "spray", "method": name, "scenarios": len(r),
                          "mean_rank": round(float(r.mean()), 4), "median_rank": round(float(np.median(r)), 4),
                          "worst_rank": round(float(r.max()), 4), "decision_ms": round(float(np.median(times)), 3)}, separators=(",", ":")))
    print(f"paths per scenario: min {min(n_paths)} max {max(n_paths)}", file=sys.stderr)


def raycast(quick: bool):
    """Embree (embreex) vs CGAL AABB tree on the same spray rays into the torso."""
    from hhr.spray.mesh import torso_target
    t = torso_target("area")
    rng = np.random.default_rng(0)
    n = 200_000 if quick else 1_000_000
    pos = np.array([-0.25, 0.0, 0.35])
    d = spray_directions(np.eye(3), n, 0.15, rng)
    o = np.broadcast_to(pos, d.shape)
    e = EmbreeCaster(t)
    ems, (fe, de) = median_time(lambda: e.cast(o, d), 3)
    c = CgalCaster(t)
    fc, dc = c.cast(o, d, repeats=3)
    agree = float(np.mean(fe == fc))
    print(json.dumps({"bench": "spray-raycast", "caster": "embree", "faces": t.n_cells, "rays": n,
                      "rays_per_s": round(n / ems * 1e3), "agree_with_cgal": round(agree, 5)}, separators=(",", ":")))
    print(json.dumps({"bench": "spray-raycast", "caster": "cgal-aabb", "faces": t.n_cells, "rays": n,
                      "rays_per_s": c.last_timing["rays_per_s"], "build_ms": c.last_timing["build_ms"]}, separators=(",", ":")))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="a subset of the scenarios, under a minute")
    ap.add_argument("--raycast", action="store_true", help="compare the ray casters instead")
    ap.add_argument("--scenarios", type=int, default=None, help="number of scenarios (default 32, quick 6)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="planner.* or nozzle.* override, e.g. --set planner.edge_score=need")
    a = ap.parse_args()
    if a.raycast:
        raycast(a.quick)
        return 0
    n = a.scenarios or (6 if a.quick else 32)
    methods(n, 5 if a.quick else 9, a.quick, a.overrides)
    return 0


if __name__ == "__main__":
    sys.exit(main())
