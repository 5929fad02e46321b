"""make bench-drawing: the four phrases x both tactical modes x expert/novice.

Closed loop of hhr.sim.drawing (simulated hand with the ch. 5 error model, ideal
tip, the real tactical planner) with the planner parameters of
config/drawing.toml. One JSON line per case: finish time (median over seeds),
the lower bound (total line length / drawing speed) and their ratio. Target:
expert within 1.10x of the lower bound in both modes.
"""
from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from hhr.benchtime import Plan, cpu_slowdown
from hhr.drawing.config import load_config
from hhr.sim.drawing import simulate
from hhr.sim.person import HANDS
from hhr.drawing.task import PHRASES, phrase_task

ROOT = Path(__file__).resolve().parents[1]
EXPECTED_RATIO = 1.3     # finish / lower bound, between the expert's ~1.1 and the novice's
CPU_PER_SIM_S = 0.021    # CPU s per simulated s at dt 0.01 (one run of "Atropa Belladonna", 21 Dec 2026)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--config", default=str(ROOT / "config" / "drawing.toml"))
    ap.add_argument("--seeds", type=int, default=3, help="runs per case; the median finish time is reported")
    ap.add_argument("--phrases", default=",".join(PHRASES))
    ap.add_argument("--dt", type=float, default=0.01, help="closed-loop step, s (the planner is rate-agnostic)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    cfg = load_config(args.config, args.set)
    phrases = args.phrases.split(",")
    tasks = {p: phrase_task(p, cfg.task.cap_height_m, plane=cfg.plane()) for p in phrases}
    # the work about to be done, in simulated seconds: each run draws at least the lower bound
    # (EXPECTED_RATIO x it, typically), at CPU_PER_SIM_S of CPU per simulated second at dt 0.01
    per_case = {p: t.lower_bound_s(cfg.planner.draw_speed_mps) * EXPECTED_RATIO for p, t in tasks.items()}
    n_runs = len(phrases) * 2 * 2 * args.seeds
    sim_left = sum(per_case.values()) * 2 * 2 * args.seeds
    slow, why = cpu_slowdown()
    cost = CPU_PER_SIM_S * 0.01 / args.dt * slow
    steps = [(f"{p} {mode} {user}", per_case[p] * args.seeds * cost)
             for p in phrases for mode in ("robot", "user") for user in ("expert", "novice")]
    plan = Plan("drawing", steps, f"{n_runs} closed-loop runs ({len(phrases)} phrases x 2 modes x 2 users x "
                f"{args.seeds} seeds), about {sim_left / 60:.0f} min of simulated drawing at dt {args.dt} s, "
                f"{CPU_PER_SIM_S * 0.01 / args.dt * 1e3:.0f} ms of CPU per simulated s, {why}",
                quick="" if args.seeds == 1 else "bench/run drawing --seeds 1").start()
    for phrase in phrases:
        task = tasks[phrase]
        for mode in ("robot", "user"):
            pc = cfg.planner_for(mode)
            for user in ("expert", "novice"):
                runs = [simulate(task, pc, HANDS[user], seed=s, dt=args.dt) for s in range(args.seeds)]
                plan.done()
                done = [r.finish_s for r in runs if r.finish_s is not None]
                lb = runs[0].lower_bound_s
                finish = statistics.median(done) if len(done) == len(runs) else None
                print(json.dumps({"bench": "drawing", "phrase": phrase, "mode": mode, "user": user,
                                  "finish_s": None if finish is None else round(finish, 2),
                                  "lower_bound_s": round(lb, 2),
                                  "ratio": None if finish is None else round(finish / lb, 4)}), flush=True)


if __name__ == "__main__":
    main()
