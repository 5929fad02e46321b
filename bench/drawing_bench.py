"""make bench-drawing: the four phrases x both tactical modes x expert/novice.

Closed loop of hhr.drawing.sim (simulated hand with the ch. 5 error model, ideal
tip, the real tactical planner) with the planner parameters of
config/drawing.toml. One JSON line per case: finish time (median over seeds),
the lower bound (total line length / drawing speed) and their ratio. Target:
expert within 1.10x of the lower bound in both modes.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

from hhr.drawing.process import load_config
from hhr.drawing.sim import HANDS, simulate
from hhr.drawing.task import PHRASES, phrase_task

ROOT = Path(__file__).resolve().parents[1]
EXPECTED_RATIO = 1.3     # finish / lower bound, between the expert's ~1.1 and the novice's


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
    # (EXPECTED_RATIO x it, typically); wall per simulated second is measured on the first run
    per_case = {p: t.lower_bound_s(cfg.planner.draw_speed_mps) * EXPECTED_RATIO for p, t in tasks.items()}
    n_runs = len(phrases) * 2 * 2 * args.seeds
    sim_left = sum(per_case.values()) * 2 * 2 * args.seeds
    print(f"bench drawing: {n_runs} closed-loop runs ({len(phrases)} phrases x 2 modes x 2 users x {args.seeds} "
          f"seeds), about {sim_left / 60:.0f} min of simulated drawing at dt {args.dt} s; the wall-clock estimate "
          f"follows the first case", file=sys.stderr, flush=True)
    wall, sim_done, k = 0.0, 0.0, 0
    for phrase in phrases:
        task = tasks[phrase]
        for mode in ("robot", "user"):
            pc = cfg.planner_for(mode)
            for user in ("expert", "novice"):
                t0 = time.monotonic()
                runs = [simulate(task, pc, HANDS[user], seed=s, dt=args.dt) for s in range(args.seeds)]
                wall += time.monotonic() - t0
                sim_done += per_case[phrase] * args.seeds
                sim_left -= per_case[phrase] * args.seeds
                k += len(runs)
                print(f"bench drawing: {k}/{n_runs} runs, {wall / 60:.1f} min, about "
                      f"{wall / sim_done * sim_left / 60:.1f} min left", file=sys.stderr, flush=True)
                done = [r.finish_s for r in runs if r.finish_s is not None]
                lb = runs[0].lower_bound_s
                finish = statistics.median(done) if len(done) == len(runs) else None
                print(json.dumps({"bench": "drawing", "phrase": phrase, "mode": mode, "user": user,
                                  "finish_s": None if finish is None else round(finish, 2),
                                  "lower_bound_s": round(lb, 2),
                                  "ratio": None if finish is None else round(finish / lb, 4)}), flush=True)


if __name__ == "__main__":
    main()
