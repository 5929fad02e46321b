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
from pathlib import Path

from hhr.drawing.process import load_config
from hhr.drawing.sim import HANDS, simulate
from hhr.drawing.task import PHRASES, phrase_task

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--config", default=str(ROOT / "config" / "drawing.toml"))
    ap.add_argument("--seeds", type=int, default=3, help="runs per case; the median finish time is reported")
    ap.add_argument("--phrases", default=",".join(PHRASES))
    ap.add_argument("--dt", type=float, default=0.01, help="closed-loop step, s (the planner is rate-agnostic)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    cfg = load_config(args.config, args.set)
    for phrase in args.phrases.split(","):
        task = phrase_task(phrase, cfg.task.cap_height_m, plane=cfg.plane())
        for mode in ("robot", "user"):
            pc = cfg.planner_for(mode)
            for user in ("expert", "novice"):
                runs = [simulate(task, pc, HANDS[user], seed=s, dt=args.dt) for s in range(args.seeds)]
                done = [r.finish_s for r in runs if r.finish_s is not None]
                lb = runs[0].lower_bound_s
                finish = statistics.median(done) if len(done) == len(runs) else None
                print(json.dumps({"bench": "drawing", "phrase": phrase, "mode": mode, "user": user,
                                  "finish_s": None if finish is None else round(finish, 2),
                                  "lower_bound_s": round(lb, 2),
                                  "ratio": None if finish is None else round(finish / lb, 4)}), flush=True)


if __name__ == "__main__":
    main()
