"""``hhr log info LOG``, ``hhr log export LOG -o RUN.mcap`` and ``hhr bus stats``."""
from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path


def register(sub):
    p = sub.add_parser("log", help="inspect lcm-logger logs")
    ls = p.add_subparsers(dest="log_command", metavar="SUBCOMMAND")
    info = ls.add_parser("info", help="per channel: message count, rate, time span; the mocap latency",
                         description="Summarise an lcm-logger log: each channel's count, rate and span "
                         "in bus time (the messages' utime) and log time (when the logger got them), "
                         "and for rigid bodies the latency utime_recv - utime.")
    info.add_argument("log", help="an lcm-logger file, or a run folder containing bus.lcmlog")
    info.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    info.add_argument("--strict", action="store_true",
                      help="exit 1 if the log is damaged (truncated, or bytes that are no event)")
    info.add_argument("--manifest", action="store_true",
                      help="print the log's manifest in full (rig config and every recorded file's text)")
    info.set_defaults(func=cmd_info)
    ex = ls.add_parser("export", help="convert a log to MCAP for Foxglove / PlotJuggler",
                       description="Write every channel of an lcm-logger log into an MCAP file: each hhr "
                       "message as JSON with a JSON Schema generated from lcmtypes/*.lcm (log time = when the "
                       "logger got it, publish time = its bus utime), plus Foxglove's well-known messages: "
                       "/tf (world -> robot, mocap, truth; robot -> tool from JOINT_STATE), /scene/drawing and "
                       "/scene/paint (from the run's scene.json), /log (RIG_STATUS). Streamed: memory stays "
                       "flat whatever the log's size.")
    ex.add_argument("log", help="an lcm-logger file, or a run folder containing bus.lcmlog")
    ex.add_argument("-o", "--output", help="the MCAP file to write (default: LOG with .mcap)")
    ex.add_argument("--scene", help="scene JSON for the task lines / spray mesh (default: scene.json beside "
                    "the log, if any)")
    ex.add_argument("--no-progress", action="store_true", help="no progress bar")
    ex.add_argument("--json", action="store_true", help="print the counts as one JSON object")
    ex.set_defaults(func=cmd_export)
    play = ls.add_parser("play", help="play a log onto the bus, without PM_* and RIG_STATUS",
                         description="Publish a log's messages with their recorded timing. The procman "
                         "channels (PM_*: a live deputy obeys recorded orders up to 60 s old) and the "
                         "recorded rig's RIG_STATUS are never replayed; their counts are printed.")
    play.add_argument("log", nargs="?", help="an lcm-logger file or a run folder (default with --latest: the newest)")
    play.add_argument("--latest", action="store_true",
                      help="without LOG: play the newest logs/*/bus.lcmlog ($HHR_LOG_ROOT)")
    play.add_argument("--speed", type=float, default=1.0, help="playback speed factor (0: as fast as possible)")
    play.add_argument("--lcm-url", help="LCM URL (default $LCM_DEFAULT_URL)")
    play.set_defaults(func=cmd_play)
    outp = ls.add_parser("output", help="print what commands wrote to stdout/stderr under procman (PM_OUTPUT)",
                         description="procman's deputy publishes its children's output on PM_OUTPUT (there "
                         "is no per-command file under a real deputy); the rig's logger records it. Print "
                         "it from the log: every command's, prefixed with deputy/command, or one's.")
    outp.add_argument("log", help="an lcm-logger file or a run folder")
    outp.add_argument("command", nargs="?", help="only this command id (\"\": the deputy's own messages)")
    outp.add_argument("--deputy", help="only commands of this deputy")
    outp.set_defaults(func=cmd_output)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])

    b = sub.add_parser("bus", help="listen to the live bus")
    bs = b.add_subparsers(dest="bus_command", metavar="SUBCOMMAND")
    st = bs.add_parser("stats", help="count what the bus carries until stopped (Ctrl-C/SIGTERM) or --for",
                       description="Listen to every channel and print the same summary as `hhr log info` "
                       "when stopped; log time is this listener's receive time.")
    st.add_argument("--for", dest="for_s", type=float, help="listen this many seconds, then report")
    st.add_argument("--json", action="store_true", help="JSON instead of a table")
    st.add_argument("--out", help="also write the JSON summary to this file")
    st.add_argument("--lcm-url", help="LCM URL (default $LCM_DEFAULT_URL)")
    st.set_defaults(func=cmd_bus_stats)
    b.set_defaults(func=lambda a: (b.print_help(), 2)[1])


def resolve_log(path: str) -> Path:
    p = Path(path)
    if p.is_dir():
        p = p / "bus.lcmlog"
    return p


def existing_log(path, program: str) -> Path | None:
    """``path`` (a log, or a run folder holding bus.lcmlog) if it exists, else None after
    saying so on stderr as ``program`` (whatever else is wrong with it the reader names)."""
    p = resolve_log(path)
    if not p.exists():
        print(f"{program}: {p}: no such log", file=sys.stderr)
        return None
    return p


def cmd_info(args) -> int:
    from hhr.busstats import format_table, from_log
    path = existing_log(args.log, "hhr log info")
    if path is None:
        return 2
    try:
        st = from_log(path)
    except ValueError as e:
        print(f"hhr log info: {e}", file=sys.stderr)
        return 2
    if args.manifest:
        return print_manifest(st.manifest, path)
    s = st.summary()
    s["log"] = str(path)
    s["bytes"] = st.size
    print(json.dumps(s, sort_keys=True) if args.json else f"{path} ({st.size} bytes)\n" + format_table(s))
    if st.problems:
        print(f"hhr log info: {path} is damaged: {len(st.problems)} problem(s), "
              f"{sum(p.skipped for p in st.problems)} bytes skipped", file=sys.stderr)
        return 1 if args.strict else 0
    return 0


def print_manifest(m, path) -> int:
    if m is None:
        print(f"hhr log info: {path}: no LOG_MANIFEST in this log", file=sys.stderr)
        return 1
    from hhr.busstats import format_manifest, manifest_summary
    print(format_manifest(manifest_summary(m)))
    print(f"  logger: {m.command_line}")
    print(f"\n== rig config {m.rig_config_path}\n{m.rig_config}")
    for p, t in zip(m.file_path, m.file_text):
        print(f"== {p}\n{t}")
    return 0


def cmd_export(args) -> int:
    from hhr.foxglove.export import export, find_scene
    from hhr import scene as hscene
    path = existing_log(args.log, "hhr log export")
    if path is None:
        return 2
    out = Path(args.output) if args.output else path.with_suffix(".mcap")
    scene_path = Path(args.scene) if args.scene else find_scene(path)
    scene = None
    if scene_path is not None:
        try:
            scene = hscene.load(scene_path)
        except (OSError, hscene.SceneError) as e:
            print(f"hhr log export: {e}", file=sys.stderr)
            return 2
    t0 = time.monotonic()
    try:
        r = export(path, out, scene=scene, progress=not args.no_progress and sys.stderr.isatty())
    except OSError as e:
        print(f"hhr log export: {e}", file=sys.stderr)
        return 2
    s = r.summary()
    s.update(log=str(path), output=str(out), scene=str(scene_path) if scene_path else None,
             export_s=round(time.monotonic() - t0, 3))
    if args.json:
        print(json.dumps(s, sort_keys=True))
    else:
        print(f"{out}: {r.messages_in} bus messages -> {r.messages_out} MCAP messages on {len(r.topics)} topics "
              f"in {s['export_s']} s" + (f" (scene {scene_path})" if scene_path else ""))
        for ch, n in sorted(r.undecoded.items()):
            print(f"  {ch}: {n} messages not hhr types (unknown fingerprint or malformed), not exported",
                  file=sys.stderr)
        for k, n in sorted(r.derive_errors.items()):
            print(f"  derived view failed {n}x: {k}", file=sys.stderr)
    return 0


def cmd_bus_stats(args) -> int:
    import lcm
    from hhr.bus import lcm_url
    from hhr.busstats import BusStats, format_table
    lc = lcm.LCM(lcm_url(args.lcm_url))
    st = BusStats()
    from hhr.bus import SUBSCRIPTION_QUEUE
    sub = lc.subscribe(".*", lambda ch, data: st.add(ch, int(time.time() * 1e6), data))
    sub.set_queue_capacity(SUBSCRIPTION_QUEUE)
    stop = [False]
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.__setitem__(0, True))
    t_end = time.monotonic() + args.for_s if args.for_s else None
    errors = 0
    while not stop[0] and (t_end is None or time.monotonic() < t_end):
        try:
            lc.handle_timeout(100)
            errors = 0
        except OSError:
            # a signal interrupted liblcm's select(); Python runs the handler
            # (setting stop) right after this. A real fault repeats: give up.
            errors += 1
            if errors > 20:
                raise
    summary = st.summary()
    if args.out:
        Path(args.out).write_text(json.dumps(summary, sort_keys=True))
    print(json.dumps(summary, sort_keys=True) if args.json else format_table(summary))
    return 0


def cmd_play(args) -> int:
    import lcm
    from hhr.bus import lcm_url
    from hhr.replay import latest_log, play
    path: Path | None
    if args.log:
        path = resolve_log(args.log)
    elif args.latest:
        path = latest_log()
        if path is None:
            print("hhr log play: --latest: no logs/*/bus.lcmlog found (give the log)", file=sys.stderr)
            return 2
    else:
        print("hhr log play: give a LOG or --latest", file=sys.stderr)
        return 2
    if not path.is_file():
        print(f"hhr log play: {path}: no such log", file=sys.stderr)
        return 2
    if args.speed < 0:
        print(f"hhr log play: --speed {args.speed}: must be >= 0", file=sys.stderr)
        return 2
    lc = lcm.LCM(lcm_url(args.lcm_url))
    stop = [False]
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.__setitem__(0, True))
    print(f"hhr log play: {path} at x{args.speed:g}", file=sys.stderr, flush=True)
    from hhr.busstats import format_manifest, manifest_summary
    from hhr.lcmlog import read_manifest
    try:
        man = read_manifest(path)
    except (OSError, ValueError) as e:   # hhr.lcmlog.LogError: not a log at all
        print(f"hhr log play: {path}: {e}", file=sys.stderr)
        return 1
    print(format_manifest(manifest_summary(man)) if man is not None
          else "no LOG_MANIFEST: this log does not say what recorded it", file=sys.stderr, flush=True)
    try:
        n = play(path, lc.publish, args.speed, should_stop=lambda: stop[0])
    except (OSError, ValueError) as e:   # hhr.lcmlog.LogError: not a log at all
        print(f"hhr log play: {path}: {e}", file=sys.stderr)
        return 1
    skipped = ", ".join(f"{ch} {k}" for ch, k in sorted(n["skipped"].items())) or "none"
    print(f"hhr log play: {n['played']} messages played; not replayed (procman/rig status): {skipped}",
          file=sys.stderr)
    for p in n["problems"]:
        print(f"hhr log play: {path}: damaged log, {p}", file=sys.stderr)
    return 0


def cmd_output(args) -> int:
    path = existing_log(args.log, "hhr log output")
    if path is None:
        return 2
    from hhr import pm
    n = 0
    try:
        at_line_start: dict[tuple[str, str], bool] = {}
        last: list = [None, False]   # the last command written, and whether its line is open
        for _utime, dep, cid, text in pm.command_output(path, args.command, args.deputy):
            n += 1
            if args.command is not None:
                sys.stdout.write(text)
                continue
            key = (dep, cid)
            # the deputy's pty ends lines with \r\n; a status line rewrites itself with \r
            text = text.replace("\r\n", "\n").replace("\r", "\n")
            for piece in text.splitlines(keepends=True):
                if last[0] != key and last[1]:
                    sys.stdout.write("\n")      # another command's unfinished line
                    at_line_start[last[0]] = True
                if at_line_start.get(key, True):
                    sys.stdout.write(f"[{dep}/{cid or '(deputy)'}] ")
                sys.stdout.write(piece)
                at_line_start[key] = piece.endswith("\n")
                last[:] = [key, not at_line_start[key]]
    except (OSError, ValueError) as e:   # hhr.lcmlog.LogError: not a log at all
        print(f"hhr log output: {path}: {e}", file=sys.stderr)
        return 1
    if n == 0:
        what = f"command {args.command!r}" if args.command is not None else "any command"
        print(f"hhr log output: {path}: no PM_OUTPUT of {what} (recorded under procman's deputy?)", file=sys.stderr)
        return 1
    return 0
