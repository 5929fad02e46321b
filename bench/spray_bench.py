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
import json
import os
import subprocess
import sys
import time
from pathlib import Path

# Whether the user chose the BLAS threads (before hhr, imported below, sets its default of 1):
# the baseline's worker must run as that revision ran, with its own default, not with ours.
USER_BLAS_THREADS = os.environ.get("OPENBLAS_NUM_THREADS")

import numpy as np  # noqa: E402

from hhr.benchtime import Plan, cpu_slowdown  # noqa: E402
from hhr.spray import planner as P
from hhr.spray import scenarios as S
from hhr.spray.raycast import CgalCaster, EmbreeCaster
from hhr.spray.spray import spray_directions
from spray_worker import configs   # bench/: the worker's option reading, one copy

# CPU seconds measured here (21 Dec 2026): a scenario's exhaustive ranking of ~2187
# paths dominates (planner and greedy decisions are milliseconds); the baseline
# comparison starts two worker processes and decides each scenario (repeats + 1) x 2
SCENARIO_CPU_S = 3.5
COMPARE_START_CPU_S = 10.0
COMPARE_DECISION_CPU_S = 0.03
EMBREE_RAYS_PER_CPU_S, CGAL_RAYS_PER_CPU_S = 3.6e6, 0.26e6   # spray README, the torso


def median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.thread_time()     # CPU time on this core (the machine is shared)
        out = fn()
        ts.append(time.thread_time() - t0)
    return float(np.median(ts)) * 1e3, out


class Worker:
    """bench/spray_worker.py over a checkout's py_modules, in its own process."""

    def __init__(self, tree: Path, overrides, n: int):
        env = dict(os.environ, PYTHONPATH=str(tree / "py_modules"))
        if USER_BLAS_THREADS is None:
            # each revision with the BLAS threads it chose itself: today's hhr sets one, 9b9eec0
            # left OpenBLAS's default (a thread per core), whose second thread the process CPU
            # time of a decision counts (bench/spray_worker.py)
            env.pop("OPENBLAS_NUM_THREADS", None)
        ext = tree / "build" / "python"
        if ext.is_dir():
            env["HHR_PYTHON_EXT"] = str(ext)
        else:
            env.pop("HHR_PYTHON_EXT", None)
        here = Path(__file__).resolve().parent
        self.p = subprocess.Popen([sys.executable, str(here / "spray_worker.py")], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True, env=env, cwd=str(tree))
        self.hhr = self.ask({"cmd": "setup", "n": n, "overrides": list(overrides)})["hhr"]
        if not Path(self.hhr).resolve().is_relative_to((tree / "py_modules").resolve()):
            raise SystemExit(f"spray_bench: the worker for {tree} imported hhr from {self.hhr}")

    def ask(self, req):
        self.p.stdin.write(json.dumps(req) + "\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline()
        if not line:
            raise SystemExit(f"spray_bench: worker exited (code {self.p.wait()})")
        out = json.loads(line)
        if "error" in out:
            raise SystemExit(f"spray_bench: worker: {out['error']}")
        return out

    def close(self):
        self.p.stdin.close()
        self.p.wait(timeout=60)


def compare(ks, repeats, overrides, baseline: Path, baseline_rev: str):
    """Today's code and the baseline's, each in its own worker, one decision at a time,
    alternating (ABBA order per repeat); per scenario the median of each, then the
    median over scenarios. Returns (per-scenario levels of today's code, the figures)."""
    root = Path(__file__).resolve().parents[1]
    cur, old = Worker(root, overrides, 32), Worker(baseline, overrides, 32)
    print(f"comparing {cur.hhr} with {old.hhr} ({baseline_rev})", file=sys.stderr)
    fig = {w: {"cpu": [], "thread": [], "wall": [], "levels": [], "parts": []} for w in ("cur", "old")}
    for k in ks:
        per = {w: {"cpu": [], "thread": [], "wall": [], "levels": None, "parts": []} for w in fig}
        for w, wk in (("cur", cur), ("old", old)):
            wk.ask({"cmd": "decide", "k": k})            # warm: the scenario's target, caches
        for r in range(repeats):
            order = (("cur", cur), ("old", old)) if r % 2 == 0 else (("old", old), ("cur", cur))
            for w, wk in order:
                out = wk.ask({"cmd": "decide", "k": k})
                per[w]["cpu"].append(out["cpu_ms"])
                per[w]["wall"].append(out["wall_ms"])
                per[w]["thread"].append(out.get("thread_ms", out["cpu_ms"]))
                per[w]["parts"].append(out["parts_ms"])
                if per[w]["levels"] is not None and per[w]["levels"] != out["levels"]:
                    raise SystemExit(f"spray_bench: scenario {k}: {w} decided differently on a repeat")
                per[w]["levels"] = out["levels"]
        for w in fig:
            fig[w]["cpu"].append(float(np.median(per[w]["cpu"])))
            fig[w]["wall"].append(float(np.median(per[w]["wall"])))
            fig[w]["thread"].append(float(np.median(per[w]["thread"])))
            fig[w]["levels"].append(per[w]["levels"])
            fig[w]["parts"].append({p: float(np.median([x[p] for x in per[w]["parts"]])) for p in per[w]["parts"][0]})
        print(f"scenario {k:2d}: today {fig['cur']['cpu'][-1]:.2f} ms, {baseline_rev} {fig['old']['cpu'][-1]:.2f} ms CPU "
              f"(main thread {fig['cur']['thread'][-1]:.2f}, {fig['old']['thread'][-1]:.2f})",
              file=sys.stderr)
    cur.close()
    old.close()
    return fig


def methods(n_scen: int, repeats: int, quick: bool, overrides=(), baseline: Path | None = None,
            baseline_rev: str = ""):
    cfg, noz = configs(overrides)
    base = S.plate()
    caster = EmbreeCaster(base)
    ks = sorted(set(np.linspace(0, 31, n_scen).round().astype(int).tolist()))
    res = {"planner": ([], []), "greedy": ([], [])}
    n_paths = []
    slow, why = cpu_slowdown()
    steps = ([("baseline comparison", (COMPARE_START_CPU_S + len(ks) * (repeats + 1) * 2 * COMPARE_DECISION_CPU_S)
               * slow)] if baseline is not None else [])
    steps += [(f"scenario {k}", SCENARIO_CPU_S * slow) for k in ks]
    plan = Plan("spray", steps, f"{len(ks)} scenarios ranked by exhaustive simulation, ~{SCENARIO_CPU_S:g} s of CPU "
                f"each{', and the baseline timed alternately first' if baseline is not None else ''}, {why}",
                quick="" if quick else "make bench-spray QUICK=1").start()
    fig = compare(ks, repeats, overrides, baseline, baseline_rev) if baseline is not None else None
    if baseline is not None:
        plan.done()
    base_ranks = []
    for i, k in enumerate(ks):
        t, snap, paint = S.scenario(k, 32, target=base)
        if fig is None:
            ms, d = median_time(lambda: P.decide(t, paint.copy(), snap, cfg, noz, caster), repeats)
            levels = d.levels
        else:
            ms, levels = fig["cur"]["cpu"][i], fig["cur"]["levels"][i]
        scene = P.prepare(t, snap, cfg, noz, caster)           # every face's line of sight, for the baselines
        j0, m0 = P.start_state(snap, cfg)
        pp = paint[scene.idx]
        scores = P.exhaustive_scores(scene, pp, snap, j0, m0, cfg, noz)
        n_paths.append(len(scores))

        def greedy():
            sc = P.prepare(t, snap, cfg, noz, caster)
            return P.greedy_path(sc, paint[sc.idx], snap, j0, m0, cfg, noz)
        gms, (glev, _) = median_time(greedy, max(1, repeats // 3))
        rp, rg = P.rank_fraction(scores, levels), P.rank_fraction(scores, glev)
        if fig is not None:
            base_ranks.append(P.rank_fraction(scores, fig["old"]["levels"][i]))
        res["planner"][0].append(rp)
        res["planner"][1].append(ms)
        res["greedy"][0].append(rg)
        res["greedy"][1].append(gms)
        print(f"scenario {k:2d}: paths {len(scores)} planner rank {rp:.3f} ({ms:.2f} ms) "
              f"greedy rank {rg:.3f} ({gms:.1f} ms)", file=sys.stderr)
        plan.done()
    for name, (ranks, times) in res.items():
        r = np.array(ranks)
        line = {"bench": "spray", "method": name, "scenarios": len(r),
                "mean_rank": round(float(r.mean()), 4), "median_rank": round(float(np.median(r)), 4),
                "worst_rank": round(float(r.max()), 4), "decision_ms": round(float(np.median(times)), 3)}
        if name == "planner" and fig is not None:
            cur_ms, old_ms = float(np.median(fig["cur"]["cpu"])), float(np.median(fig["old"]["cpu"]))
            cur_w, old_w = float(np.median(fig["cur"]["wall"])), float(np.median(fig["old"]["wall"]))
            parts = lambda w: {p: round(float(np.median([x[p] for x in fig[w]["parts"]])), 3)
                               for p in fig[w]["parts"][0]}
            cur_t, old_t = float(np.median(fig["cur"]["thread"])), float(np.median(fig["old"]["thread"]))
            line.update({"decision_wall_ms": round(cur_w, 3), "decision_main_thread_ms": round(cur_t, 3),
                         "baseline_rev": baseline_rev, "baseline_decision_main_thread_ms": round(old_t, 3),
                         "baseline_decision_ms": round(old_ms, 3), "baseline_decision_wall_ms": round(old_w, 3),
                         "speedup": round(old_ms / cur_ms, 2), "speedup_wall": round(old_w / cur_w, 2),
                         "speedup_per_scenario_median": round(float(np.median(
                             np.array(fig["old"]["cpu"]) / np.array(fig["cur"]["cpu"]))), 2),
                         "baseline_mean_rank": round(float(np.mean(base_ranks)), 4),
                         "same_path_as_baseline": int(sum(a == b for a, b in zip(fig["cur"]["levels"], fig["old"]["levels"]))),
                         "parts_ms": parts("cur"), "baseline_parts_ms": parts("old")})
        print(json.dumps(line, separators=(",", ":")))
    print(f"paths per scenario: min {min(n_paths)} max {max(n_paths)}", file=sys.stderr)


def raycast(quick: bool):
    """Embree (embreex) vs CGAL AABB tree on the same spray rays into the torso."""
    from hhr.spray.mesh import torso_target
    t = torso_target("area")
    rng = np.random.default_rng(0)
    n = 200_000 if quick else 1_000_000
    pos = np.array([-0.25, 0.0, 0.35])
    slow, why = cpu_slowdown()
    plan = Plan("spray-raycast", [("embree", 3 * n / EMBREE_RAYS_PER_CPU_S * slow),
                                  ("cgal", 3 * n / CGAL_RAYS_PER_CPU_S * slow)],
                f"{n} rays 3 times into the torso with each caster, Embree ~{EMBREE_RAYS_PER_CPU_S / 1e6:g} M "
                f"and CGAL ~{CGAL_RAYS_PER_CPU_S / 1e6:g} M rays per CPU s, {why}",
                quick="" if quick else "make bench-spray RAYCAST=1 QUICK=1").start()
    d = spray_directions(np.eye(3), n, 0.15, rng)
    o = np.broadcast_to(pos, d.shape)
    e = EmbreeCaster(t)
    ems, (fe, de) = median_time(lambda: e.cast(o, d), 3)
    plan.done()
    c = CgalCaster(t)
    fc, dc = c.cast(o, d, repeats=3)
    plan.done()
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
    ap.add_argument("--baseline", type=Path, default=None, metavar="DIR",
                    help="a checkout of another revision: time its planner alternately with today's (same run)")
    ap.add_argument("--baseline-rev", default="", help="the revision's name for the output line")
    a = ap.parse_args()
    if a.baseline is not None and not (a.baseline / "py_modules" / "hhr" / "spray" / "planner.py").is_file():
        ap.error(f"--baseline {a.baseline}: no py_modules/hhr/spray/planner.py there")
    if a.raycast:
        raycast(a.quick)
        return 0
    n = a.scenarios or (6 if a.quick else 32)
    methods(n, 5 if a.quick else 9, a.quick, a.overrides, a.baseline, a.baseline_rev or str(a.baseline))
    return 0


if __name__ == "__main__":
    sys.exit(main())
