"""hhr drawing: look at drawing tasks and run the closed-loop simulation."""
from __future__ import annotations

import json


def _task(args):
    from hhr.drawing.config import DEFAULT_CONFIG, load_config
    sets = list(args.set)
    if getattr(args, "svg", None):
        sets.append(f"task.svg={json.dumps(args.svg)}")
    if getattr(args, "phrase", None):
        sets.append(f"task.phrase={json.dumps(args.phrase)}")
    cfg = load_config(args.config or DEFAULT_CONFIG, sets)
    return cfg, cfg.build_task(DEFAULT_CONFIG.parents[1])


def _info(args) -> int:
    from hhr.drawing.store import LineStore
    cfg, task = _task(args)
    kinds: dict[str, int] = {}
    for ln in task.lines:
        kinds[ln.kind] = kinds.get(ln.kind, 0) + 1
    h, xe, ye = LineStore(task).heatmap(2 * cfg.planner.reach_radius_m)
    print(json.dumps({"task": task.name, "lines": len(task.lines), "kinds": kinds,
                      "length_m": round(task.total_length, 4),
                      "lower_bound_s": round(task.lower_bound_s(cfg.planner.draw_speed_mps), 2),
                      "heatmap_m": [[round(v, 4) for v in row] for row in h[::-1]]}))
    return 0


def _sim(args) -> int:
    from hhr.sim.drawing import simulate
    from hhr.sim.person import HANDS
    cfg, task = _task(args)
    r = simulate(task, cfg.planner_for(args.mode), HANDS[args.user], seed=args.seed)
    print(json.dumps({"task": task.name, "mode": args.mode, "user": args.user, "seed": args.seed,
                      "finish_s": None if r.finish_s is None else round(r.finish_s, 2),
                      "lower_bound_s": round(r.lower_bound_s, 2),
                      "ratio": None if r.finish_s is None else round(r.finish_s / r.lower_bound_s, 4),
                      "transits": r.n_transits, "reentries": r.n_reentries,
                      "time_at_reach_limit": round(r.limit_frac, 4)}))
    return 0 if r.finish_s is not None else 1


def register(sub) -> None:
    p = sub.add_parser("drawing", help="drawing tasks: inspect a task, simulate drawing it")
    dsub = p.add_subparsers(dest="drawing_command", metavar="SUBCOMMAND")

    def common(q):
        q.add_argument("--config", default=None, help="TOML config (default: config/drawing.toml)")
        q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
        q.add_argument("--svg", help="draw this SVG")
        q.add_argument("--phrase", help="draw this text (two words on two lines)")

    q = dsub.add_parser("info", help="lines, kinds, length, lower bound and heatmap of a task (JSON)")
    common(q)
    q.set_defaults(func=_info)
    q = dsub.add_parser("sim", help="closed-loop simulation: simulated hand, ideal tip, the planner (JSON)")
    common(q)
    q.add_argument("--mode", choices=["robot", "user"], default="robot")
    q.add_argument("--user", choices=["expert", "novice"], default="expert")
    q.add_argument("--seed", type=int, default=0)
    q.set_defaults(func=_sim)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
