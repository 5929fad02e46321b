"""``hhr rig run CONFIG`` and ``hhr rig status``."""
from __future__ import annotations

import sys
import time
from typing import Any

from hhr.process import EXIT_CONFIG_ERROR
from hhr.rig import Config, ProcmanConfigError, Runner, check_config, dump, load, new_run_dir, with_args
from hhr.rig.procman import procman_program, rig_path

ARGS_HELP = ("append TEXT to command CMD's exec string for this run (repeatable), e.g. "
             "--args planner='--set task.svg=data/svg/two_lines.svg': how a run passes optional "
             "options, the config itself stays complete (docs/rigs.md)")


def register(sub):
    p = sub.add_parser("rig", help="run a procman config (rig) on this machine, or show a running rig")
    rs = p.add_subparsers(dest="rig_command", metavar="SUBCOMMAND")

    run = rs.add_parser("run", help="run a procman config here, like procman-sheriff --no-gui --lone-ranger",
                        description="Start the commands of a procman config as local processes. Their output "
                        "goes to logs/<rig>-<timestamp>/<cmd>.stdout|stderr; the same folder holds the "
                        "rig's lcm-logger log. Ctrl-C stops everything in reverse start order.")
    run.add_argument("config", help="procman config, e.g. procman/sim-world.procman")
    run.add_argument("--script", help="run this script of the config instead of starting everything")
    run.add_argument("--for", dest="for_s", type=float, metavar="SECONDS",
                     help="stop the rig after this many seconds")
    run.add_argument("--until-exit", metavar="CMD",
                     help="stop the rig when command CMD exits (its exit code becomes the runner's)")
    run.add_argument("--run-dir", help="folder for this run's output (default: a new logs/<rig>-<timestamp>)")
    run.add_argument("--no-status", action="store_true", help="do not publish RIG_STATUS")
    run.add_argument("--args", action="append", default=[], metavar="CMD=TEXT", help=ARGS_HELP)
    run.add_argument("--check", action="store_true", help="only parse and check the config, start nothing")
    run.set_defaults(func=cmd_run)

    ck = rs.add_parser("check", help="check configs for what would break or differ under procman",
                       description="Parse each config with procman's grammar and list what would fail or "
                       "surprise under the real sheriff and deputy: programs not on PATH, a final "
                       "one-character word (procman drops it), variables a plain deputy leaves unset "
                       "(they reach the program literally), commands not naming themselves "
                       "(HHR_RIG=... HHR_PROCESS=... prefixes), attributes procman ignores. Exit 1 if any.")
    ck.add_argument("configs", nargs="+", metavar="CONFIG")
    ck.set_defaults(func=cmd_check)

    cf = rs.add_parser("config", help="write a config with extra arguments, for procman's sheriff",
                       description="Print (or write with -o) CONFIG in procman's grammar with --args applied: "
                       "what `hhr rig run CONFIG --args ...` runs, for `procman-sheriff` on a lab's machines.")
    cf.add_argument("config")
    cf.add_argument("--args", action="append", default=[], metavar="CMD=TEXT", help=ARGS_HELP)
    cf.add_argument("-o", "--out", help="write here instead of stdout")
    cf.set_defaults(func=cmd_config)

    dp = rs.add_parser("deputy", help="start procman's deputy on this machine (a lab runs one per host)",
                       description="exec procman-deputy -i ID (make procman builds it) from the repository "
                       "root, with build/bin and .venv/bin on PATH, HHR_RUN_DIR set (a new "
                       "logs/<ID>-<timestamp> unless given) and LCM_DEFAULT_URL set to --lcm-url, so the "
                       "commands it runs find their programs, their run folder and the rig's bus.")
    dp.add_argument("id", help="deputy id, as the configs' deputy = \"...\" (e.g. robot, desk)")
    dp.add_argument("--lcm-url", help="the rig's bus, for procman and the commands (default $LCM_DEFAULT_URL; "
                    "across hosts a udpm URL with ttl=1, see docs/rigs.md)")
    dp.add_argument("--run-dir", help="the commands' HHR_RUN_DIR (default: a new logs/<ID>-<timestamp>)")
    dp.set_defaults(func=cmd_deputy)

    sh = rs.add_parser("sheriff", help="start procman's sheriff headless on a config (a lab runs one)",
                       description="exec procman-sheriff --no-gui --script SCRIPT --on-script-complete observer "
                       "CONFIG: it sends each deputy it hears from its orders and keeps doing so after the "
                       "script (so a restarted deputy gets its commands back). With --args, the derived "
                       "config is written next to the run folder and loaded instead.")
    sh.add_argument("config")
    sh.add_argument("--script", default="start", help="script to run (default: start)")
    sh.add_argument("--args", action="append", default=[], metavar="CMD=TEXT", help=ARGS_HELP)
    sh.add_argument("--lone-ranger", action="store_true", help="also run a deputy 'localhost' inside the sheriff")
    sh.add_argument("--lcm-url", help="the rig's bus (default $LCM_DEFAULT_URL)")
    sh.add_argument("--run-dir", help="HHR_RUN_DIR for a lone-ranger deputy's commands")
    sh.set_defaults(func=cmd_sheriff)

    st = rs.add_parser("status", help="show what a running rig's processes are doing (from RIG_STATUS)")
    st.add_argument("--wait", type=float, default=2.5, help="seconds to listen (default 2.5)")
    st.add_argument("--lcm-url", help="LCM URL (default $LCM_DEFAULT_URL)")
    st.set_defaults(func=cmd_status)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def parse_args_opts(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        cid, sep, text = item.partition("=")
        if not sep or not cid:
            raise ValueError(f"--args {item!r}: expected CMD=TEXT")
        out[cid] = f"{out[cid]} {text}".strip() if cid in out else text
    return out


def load_with_args(path: str, items: list[str], prog: str) -> Config | None:
    """The config at ``path`` with the ``--args`` ``items`` applied; None after saying why on
    stderr as ``prog: why`` (an unreadable config, an unknown command, a malformed item): the
    caller exits ``EXIT_CONFIG_ERROR``."""
    try:
        return with_args(load(path), parse_args_opts(items))
    except (ProcmanConfigError, KeyError, ValueError) as e:
        print(f"{prog}: {e.args[0] if isinstance(e, KeyError) else e}", file=sys.stderr)
        return None


def cmd_check(args) -> int:
    bad = 0
    for path in args.configs:
        try:
            config = load(path)
        except ProcmanConfigError as e:
            print(f"hhr rig check: {e}", file=sys.stderr)
            bad += 1
            continue
        problems = check_config(config)
        for p in problems:
            print(f"hhr rig check: {p}", file=sys.stderr)
        bad += bool(problems)
        print(f"{path}: {len(config.commands)} commands, {len(config.scripts)} scripts: "
              f"{'ok' if not problems else f'{len(problems)} problem(s)'}")
    return 1 if bad else 0


def cmd_config(args) -> int:
    config = load_with_args(args.config, args.args, "hhr rig config")
    if config is None:
        return EXIT_CONFIG_ERROR
    text = f"# {args.config} with: {' '.join(args.args)}\n" + dump(config)
    if args.out:
        from pathlib import Path
        Path(args.out).write_text(text)
    else:
        sys.stdout.write(text)
    return 0


def procman_env(lcm_url: str | None, run_dir: str | None, name: str) -> dict:
    import os
    from pathlib import Path
    from hhr.bus import lcm_url as default_url
    env = dict(os.environ)
    env["PATH"] = rig_path(env.get("PATH", ""))
    env["LCM_DEFAULT_URL"] = default_url(lcm_url)
    rd = Path(run_dir) if run_dir else new_run_dir(name)
    rd.mkdir(parents=True, exist_ok=True)
    env["HHR_RUN_DIR"] = str(rd.resolve())
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def cmd_deputy(args) -> int:
    import os
    from hhr import REPO_ROOT
    exe = procman_program("procman-deputy")
    if exe is None:
        print("hhr rig deputy: procman-deputy not found: run `make procman`", file=sys.stderr)
        return 2
    env = procman_env(args.lcm_url, args.run_dir, args.id)
    print(f"hhr rig deputy: {exe} -i {args.id} on {env['LCM_DEFAULT_URL']}, run folder {env['HHR_RUN_DIR']}",
          file=sys.stderr, flush=True)
    os.chdir(REPO_ROOT)
    os.execve(exe, [exe, "-i", args.id, "-u", env["LCM_DEFAULT_URL"]], env)


def cmd_sheriff(args) -> int:
    import os
    from pathlib import Path
    from hhr import REPO_ROOT
    config = load_with_args(args.config, args.args, "hhr rig sheriff")
    if config is None:
        return EXIT_CONFIG_ERROR
    if args.script not in config.scripts:
        print(f"hhr rig sheriff: {args.config}: no script {args.script!r} (the headless sheriff needs one; "
              f"have: {', '.join(config.scripts) or 'none'})", file=sys.stderr)
        return 2
    exe = procman_program("procman-sheriff")
    if exe is None:
        print("hhr rig sheriff: procman-sheriff not found: run `make procman`", file=sys.stderr)
        return 2
    env = procman_env(args.lcm_url, args.run_dir, Path(args.config).stem)
    path = str(Path(args.config).resolve())
    if args.args:
        path = str(Path(env["HHR_RUN_DIR"]) / Path(args.config).name)
        Path(path).write_text(f"# {args.config} with: {' '.join(args.args)}\n" + dump(config))
    argv = [exe, "--no-gui", "--script", args.script, "--on-script-complete", "observer"]
    argv += ["--lone-ranger"] if args.lone_ranger else []
    argv.append(path)
    print(f"hhr rig sheriff: {' '.join(argv[1:])} on {env['LCM_DEFAULT_URL']}", file=sys.stderr, flush=True)
    os.chdir(REPO_ROOT)
    os.execve(exe, argv, env)


def cmd_run(args) -> int:
    config = load_with_args(args.config, args.args, "hhr rig")
    if config is None:
        return EXIT_CONFIG_ERROR
    for w in config.warnings:
        print(f"hhr rig: warning: {w}", file=sys.stderr)
    if args.script and args.script not in config.scripts:
        print(f"hhr rig: {args.config}: no script {args.script!r} "
              f"(have: {', '.join(config.scripts) or 'none'})", file=sys.stderr)
        return 2
    if args.until_exit and args.until_exit not in {c.id for c in config.commands}:
        print(f"hhr rig: {args.config}: no command {args.until_exit!r}", file=sys.stderr)
        return 2
    if args.check:
        problems = [p for p in check_config(config) if p not in config.warnings]
        for p in problems:
            print(f"hhr rig: warning: {p}", file=sys.stderr)
        print(f"{args.config}: {len(config.commands)} commands, {len(config.scripts)} scripts: ok")
        return 0
    from pathlib import Path
    run_dir = Path(args.run_dir) if args.run_dir else new_run_dir(Path(args.config).stem)
    run_dir.mkdir(parents=True, exist_ok=True)
    bus = None
    if not args.no_status:
        from hhr.bus import Bus
        try:
            bus = Bus(name="hhr rig")
        except RuntimeError as e:
            print(f"hhr rig: warning: {e}; not publishing RIG_STATUS", file=sys.stderr)
    tty = sys.stdout.isatty()
    runner = Runner(config, run_dir, bus=bus)
    print(f"hhr rig: running {args.config} in {run_dir}", file=sys.stderr)
    last = [0.0]

    def tick(r: Runner):
        if tty and time.monotonic() - last[0] >= 1.0:
            last[0] = time.monotonic()
            table = r.table()
            sys.stdout.write("\x1b[2J\x1b[H" + f"rig {r.rig}  ({run_dir})\n" + table + "\n")
            sys.stdout.flush()

    rc = runner.run(script=args.script, for_s=args.for_s, until_exit=args.until_exit, on_tick=tick)
    print(runner.table(), file=sys.stderr)
    print(f"hhr rig: stopped; output in {run_dir}", file=sys.stderr)
    return rc


def _prefix_env(exec_str: str) -> dict[str, str]:
    from hhr.rig.runner import separate_args
    out = {}
    for w in separate_args(exec_str):
        if "=" not in w:
            break
        k, v = w.split("=", 1)
        out[k] = v
    return out


def cmd_status(args) -> int:
    """RIG_STATUS (our runner's view and each process's own report) joined with the
    real deputies' PM_INFO (which command runs where, pid, run id, exit code)."""
    from hhr.bus import Bus
    from hhr.msgs import process_status_t as T
    names = {T.STATE_STOPPED: "stopped", T.STATE_STARTING: "starting", T.STATE_RUNNING: "running",
             T.STATE_EXITED: "exited", T.STATE_FAILED: "failed", T.STATE_STOPPING: "stopping"}
    bus = Bus(args.lcm_url, name="hhr rig status")
    runner_view: dict[tuple[str, str], Any] = {}
    own: dict[tuple[str, str], Any] = {}
    deputies: dict[str, Any] = {}

    def on_status(m):
        key = (m.rig, m.process)
        (runner_view if m.reporter == "runner" else own)[key] = m

    bus.subscribe("RIG_STATUS", T, on_status)
    try:
        from hhr import pm
        bus.subscribe(pm.INFO, pm.deputy_info_t, lambda m: deputies.__setitem__(m.deputy_id, m))
    except ImportError as e:
        print(f"hhr rig status: warning: {e}; not reading procman's PM_INFO", file=sys.stderr)
    t_end = time.monotonic() + args.wait
    while time.monotonic() < t_end:
        bus.handle(0.1)
    # the deputies' commands: (rig, command id) -> (deputy id, cmd_status_t)
    on_deputy: dict[tuple[str, str], tuple[str, Any]] = {}
    for dep_id, info in deputies.items():
        for cs in info.cmds:
            rig = _prefix_env(cs.cmd.exec_str).get("HHR_RIG", "")
            on_deputy[(rig, cs.cmd.command_id)] = (dep_id, cs)
    keys = sorted(set(runner_view) | set(own) | set(on_deputy))
    if not keys and not deputies:
        print(f"no RIG_STATUS or PM_INFO heard on {bus.url} in {args.wait:.1f} s: no rig running?")
        return 1
    for dep_id in sorted(deputies):
        info = deputies[dep_id]
        running = sum(1 for c in info.cmds if c.pid > 0)
        print(f"deputy {dep_id}: {running}/{info.ncmds} commands running, cpu load {info.cpu_load:.2f}, "
              f"{info.phys_mem_free_bytes / 2**20:.0f} MiB free")
    print(f"{'rig':<14} {'process':<18} {'deputy':<10} {'state':<9} {'pid':>7} {'restarts':>8} {'cpu%':>6} "
          f"{'MiB':>7}  counters / message")
    for key in keys:
        r, o = runner_view.get(key), own.get(key)
        d = on_deputy.get(key)
        counters = ""
        if o is not None:
            counters = " ".join(f"{n}={v}" for n, v in zip(o.counter_name, o.counter_value))
        if r is not None or d is None:
            m = r if r is not None else o
            if m is None:        # cannot be: the key is in one of the three views
                continue
            msg = " ".join(x for x in (counters, m.message, o.message if o is not None and o is not m else "") if x)
            host = d[0] if d else m.host
            print(f"{key[0]:<14} {key[1]:<18} {host:<10} {names.get(m.state, '?'):<9} {m.pid or '':>7} "
                  f"{m.restarts:>8} {m.cpu_pct:>6.1f} {m.rss_mb:>7.1f}  {msg}")
        else:
            dep_id, cs = d
            if cs.pid > 0:
                state = "running"
            else:
                state = "stopped" if cs.actual_runid == 0 or cs.exit_code == 0 else "failed"
            extra = f"run {cs.actual_runid}" + (f", exit status {cs.exit_code}" if cs.pid == 0 and cs.actual_runid else "")
            msg = " ".join(x for x in (counters, o.message if o is not None else "", extra) if x)
            print(f"{key[0]:<14} {key[1]:<18} {dep_id:<10} {state:<9} {cs.pid or '':>7} {'':>8} "
                  f"{cs.cpu_usage * 100:>6.1f} {cs.mem_rss_bytes / 2**20:>7.1f}  {msg}")
    return 0
