"""``hhr demo RIG``: the main job on a simulated rig (what `make demo` runs)."""
from __future__ import annotations


def register(sub):
    from hhr.demo import RIGS
    p = sub.add_parser("demo", help="run a simulated rig with a progress bar and a summary",
                       description="Run a simulated rig for a stretch of sim time, show progress, "
                       "and summarise what it did from its log (written to logs/<rig>-<timestamp>/).")
    p.add_argument("rig", nargs="?", default="drawing", choices=sorted(RIGS), help="which rig (default drawing)")
    p.add_argument("--seconds", type=float, help="sim seconds to run (default: the rig's)")
    p.add_argument("--speed", type=float, help="sim seconds per wall second (default: the rig's)")
    p.add_argument("--oracle", action="store_true",
                   help="drawing: also run the ORACLE (the planner steps on the simulator's TRUTH_TIP) with the "
                   "same seed and print it beside the honest run (without it, the newest oracle run of the same "
                   "config is shown, if any)")
    p.add_argument("--no-oracle", action="store_true",
                   help="spray: skip the ORACLE runs (the planner on the true paint) beside semi and auto")
    p.set_defaults(func=lambda a: __import__("hhr.demo", fromlist=["run_demo"]).run_demo(
        a.rig, a.seconds, a.speed, oracle=a.oracle, spray_oracle=not a.no_oracle))
