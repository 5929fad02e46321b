"""make bench-octree: the hhr octree against scipy's cKDTree and brute force, in one run.

One JSON line per (impl, n, k): build_ms (bulk build), query_us (one k-NN query
called from Python, median over repeats), insert_us / remove_us (one point;
cKDTree is static, so its figure is a rebuild, which is what a dynamic use of
it costs), exact (every result equal to brute force). Then the sparse heatmap
of each phrase task (ch. 8.3.2) with the octree radius query.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy.spatial import cKDTree

from hhr.benchtime import Plan, cpu_slowdown
from hhr.octree import Octree
from hhr.drawing.store import LineStore
from hhr.drawing.task import PHRASES, phrase_task


# CPU measured here (21 Dec 2026): a size's timings and exactness checks ~0.7 s per repeat at
# 2000 queries, its builds ~5 us per point per repeat; a phrase's heatmap ~10 ms
SIZE_CPU_S = 0.7
BUILD_CPU_PER_POINT_S = 5e-6
HEATMAP_CPU_S = 0.01

def per_call_us(fn, args, repeats):
    """Median over `repeats` of the mean time of one call over all args, in us."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for a in args:
            fn(*a)
        out.append((time.perf_counter() - t0) / len(args) * 1e6)
    return float(np.median(out))


def brute_knn(P, q, k):
    d = np.sqrt(np.sum((P - q) ** 2, axis=1))
    idx = np.argpartition(d, k - 1)[:k] if k < len(P) else np.arange(len(P))
    idx = idx[np.argsort(d[idx])]
    return idx, d[idx]


def weighted_brute(P, anchors, weights, k, centre, radius):
    keys = np.linalg.norm(P[:, None, :] - anchors[None], axis=2) @ weights
    idx = np.arange(len(P))
    if centre is not None:
        idx = idx[np.linalg.norm(P - centre, axis=1) <= radius]
    order = idx[np.argsort(keys[idx])][:k]
    return order, keys[order]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", default="1000,10000,100000")
    ap.add_argument("--queries", type=int, default=2000, help="queries per timing repeat")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    sizes = [int(s) for s in args.sizes.split(",")]
    slow, why = cpu_slowdown()
    q = args.queries / 2000
    steps = [(f"n={n}", (SIZE_CPU_S * q + BUILD_CPU_PER_POINT_S * n) * args.repeats * slow) for n in sizes]
    steps.append(("heatmaps", HEATMAP_CPU_S * len(PHRASES) * args.repeats * 4 * slow))
    plan = Plan("octree", steps, f"{len(sizes)} sizes x {args.repeats} repeats of {args.queries} queries (~"
                f"{SIZE_CPU_S:g} s of CPU per size and repeat at 2000 queries + the builds), then the heatmaps, {why}",
                quick="bench/run octree --repeats 2" if args.repeats > 2 else "").start()
    for n in sizes:
        # points on a 0.4 m x 0.4 m x 0.01 m slab: the end points of a drawing on a plane
        P = rng.random((n, 3)) * [0.4, 0.4, 0.01]
        Q = rng.random((args.queries, 3)) * [0.4, 0.4, 0.01]
        nq_brute = min(args.queries, max(50, 2_000_000 // n))
        # build
        b = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            tree = Octree([0, 0, 0], [0.4, 0.4, 0.4], n + args.queries)
            tree.insert_many(np.arange(n), P)
            b.append((time.perf_counter() - t0) * 1e3)
        hhr_build = float(np.median(b))
        b = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            kd = cKDTree(P)
            b.append((time.perf_counter() - t0) * 1e3)
        kd_build = float(np.median(b))
        b = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            _ = P.copy()   # what a brute-force 'build' costs: one copy of the points
            b.append((time.perf_counter() - t0) * 1e3)
        brute_build = float(np.median(b))
        # insert / remove one point
        pts = rng.random((args.queries, 3)) * [0.4, 0.4, 0.01]

        def hhr_ins_rm():
            # insert a batch of fresh points (ids n..), then remove them again
            ids = [(n + j,) for j in range(len(pts))]
            ti, tr = [], []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                for (i,), p in zip(ids, pts):
                    tree.insert(i, p)
                t1 = time.perf_counter()
                for (i,) in ids:
                    tree.remove(i)
                t2 = time.perf_counter()
                ti.append((t1 - t0) / len(pts) * 1e6)
                tr.append((t2 - t1) / len(pts) * 1e6)
            return float(np.median(ti)), float(np.median(tr))
        hhr_ins, hhr_rm = hhr_ins_rm()
        kd_reb = per_call_us(lambda: cKDTree(P), [()] * max(3, min(50, 200_000 // n)), args.repeats)
        mask = np.ones(n, bool)
        brute_ins = per_call_us(lambda i: mask.__setitem__(i, True), [(i % n,) for i in range(args.queries)], args.repeats)
        brute_rm = per_call_us(lambda i: mask.__setitem__(i, False), [(i % n,) for i in range(args.queries)], args.repeats)
        mask[:] = True
        tree.check()
        for k in (1, 8):
            # exactness against brute force on nq_brute queries
            ok_hhr = ok_kd = True
            for q in Q[:nq_brute]:
                bi, bd = brute_knn(P, q, k)
                hi, hd = tree.knn(q[0], q[1], q[2], k)
                kdd, kdi = kd.query(q, k)
                kdd, kdi = np.atleast_1d(kdd), np.atleast_1d(kdi)
                ok_hhr &= bool(np.allclose(hd, bd, rtol=0, atol=1e-12) and set(hi) == set(bi))
                ok_kd &= bool(np.allclose(kdd, bd, rtol=0, atol=1e-12) and set(kdi) == set(bi))
            qa = [tuple(q) + (k,) for q in Q]
            hhr_q = per_call_us(tree.knn, qa, args.repeats)
            kd_q = per_call_us(lambda x, y, z, kk: kd.query((x, y, z), kk), qa, args.repeats)
            br_q = per_call_us(lambda x, y, z, kk: brute_knn(P, np.array((x, y, z)), kk), qa[:nq_brute], max(1, args.repeats // 2))
            rows = [
                ("hhr", hhr_build, hhr_q, hhr_ins, hhr_rm, ok_hhr),
                ("ckdtree", kd_build, kd_q, kd_reb, kd_reb, ok_kd),
                ("brute", brute_build, br_q, brute_ins, brute_rm, True),
            ]
            for impl, bm, qu, iu, ru, ex in rows:
                print(json.dumps({"bench": "octree", "impl": impl, "n": n, "k": k, "build_ms": round(bm, 4),
                                  "query_us": round(qu, 3), "insert_us": round(iu, 3), "remove_us": round(ru, 3),
                                  "exact": ex}), flush=True)
        # the planners' metrics (eq. 8.1 with the reach filter, eq. 8.2 with 7 bias points), k = 8
        W = np.column_stack([np.full(7, 0.45), np.linspace(0, 0.4, 7), np.zeros(7)])
        R = 0.04
        metrics = {
            "eq8.1_reach": lambda q: (np.array([q, q + [0.01, 0.0, 0.0]]), np.array([0.5, 0.5]), q, R),
            "eq8.2_right_to_left": lambda q: (np.vstack([q, W]), np.r_[0.5, np.full(7, 0.5 / 7)], None, np.inf),
        }
        for name, make in metrics.items():
            args_m = [make(q) for q in Q]
            ok = True
            for a, w, c, r in args_m[:nq_brute]:
                gi, gk = tree.knn_weighted(a, w, 8, within_center=c, within_radius=r)
                bi, bk = weighted_brute(P, a, w, 8, c, r)
                ok &= bool(np.allclose(gk, bk, rtol=0, atol=1e-12) and set(gi) == set(bi))
            qu = per_call_us(lambda a, w, c, r: tree.knn_weighted(a, w, 8, within_center=c, within_radius=r),
                             args_m, args.repeats)
            print(json.dumps({"bench": "octree", "impl": "hhr", "metric": name, "n": n, "k": 8,
                              "query_us": round(qu, 3), "exact": ok}), flush=True)
        plan.done()
    # the sparse heatmap of each phrase task, pixels the size of the reach (2 x 0.04 m radius)
    for phrase in PHRASES:
        store = LineStore(phrase_task(phrase))
        store.heatmap(0.08)   # warm-up
        t = []
        for _ in range(args.repeats * 4):
            t0 = time.perf_counter()
            h, _, _ = store.heatmap(0.08)
            t.append((time.perf_counter() - t0) * 1e3)
        print(json.dumps({"bench": "octree", "case": "heatmap", "phrase": phrase, "pixel_m": 0.08,
                          "pixels": int(h.size), "lines": store.n, "ms": round(float(np.median(t)), 3),
                          "target_ms": 20.0, "length_m": round(float(h.sum()), 4),
                          "task_length_m": round(store.task.total_length, 4)}), flush=True)
    plan.done()


if __name__ == "__main__":
    main()
