"""``hhr study list|plan|run|report|sim``: user studies on the rigs, analysed from the logs."""
from __future__ import annotations

import sys


def register(sub):
    p = sub.add_parser("study", help="run user studies on a rig and analyse them from the logs",
                       description="A study is a TOML file under config/studies/ (or a path). Data goes to "
                       "$HHR_STUDY_ROOT or logs/studies/<study>/p<NN>/.")
    ss = p.add_subparsers(dest="study_command", metavar="SUBCOMMAND")

    def common(sp, participants=True):
        sp.add_argument("study", help="study id (config/studies/<id>.toml) or path to a study file")
        sp.add_argument("--root", help="folder holding the studies' data (default $HHR_STUDY_ROOT or logs/studies)")
        sp.add_argument("--tasks", help="only these tasks, comma-separated (e.g. a short pilot)")
        if participants:
            sp.add_argument("--participants", type=int, help="number of participants (default: the study file's)")

    ls = ss.add_parser("list", help="the studies in config/studies")
    ls.set_defaults(func=cmd_list)

    pl = ss.add_parser("plan", help="show the counterbalancing orders and a participant's trials")
    common(pl)
    pl.add_argument("--participant", type=int, help="show this participant's trials")
    pl.set_defaults(func=cmd_plan)

    run = ss.add_parser("run", help="run one participant's trials on the rig",
                        description="Steps through the participant's trials: starts the rig for each, "
                        "publishes TRIAL events, stops it, asks the questionnaires. Ctrl-C aborts the "
                        "running trial; --resume continues a stopped or crashed session.")
    common(run)
    run.add_argument("--participant", type=int, required=True, help="participant index, from 0")
    run.add_argument("--resume", action="store_true", help="continue a stored session")
    src = run.add_mutually_exclusive_group()
    src.add_argument("--answers", metavar="JSON", help='questionnaire answers from a file: {"tlx": {"<trial>": '
                     '{"ratings": {...}, "comparisons": {...}}}, "survey": {...}}; or "viewer": the participant '
                     'fills a form in hhr-viewer (see --viewer)')
    run.add_argument("--viewer", metavar="URL", default=None,
                     help="with --answers viewer: the viewer's control URL (with ?token=, or the token in "
                     "$HHR_VIEWER_TOKEN); default $HHR_VIEWER_URL, else http://127.0.0.1:8765/")
    src.add_argument("--simulate", action="store_true",
                     help="a simulated participant (hand error and answers from the user model)")
    run.add_argument("--speed", type=float, help="simulator speed (HHR_SIM_SPEED; 0 = unpaced)")
    run.add_argument("--lcm-url", help="LCM URL (default $LCM_DEFAULT_URL)")
    run.set_defaults(func=cmd_run)

    rep = ss.add_parser("report", help="analyse the stored logs and answers into an HTML report")
    common(rep)
    rep.add_argument("--out", help="report folder (default <root>/<study>/report)")
    rep.add_argument("--no-progress", action="store_true", help="no progress bar")
    rep.set_defaults(func=cmd_report)

    sim = ss.add_parser("sim", help="run the whole study with simulated participants, then the report")
    common(sim)
    sim.add_argument("--speed", type=float, default=None,
                     help="simulator speed (default: the study's [simulation].speed, else 0: unpaced)")
    sim.add_argument("--fresh", action="store_true",
                     help="delete the stored simulated participants first (otherwise finished ones are kept "
                     "and unfinished ones resumed: a simulated person is the same on every run)")
    sim.add_argument("--no-report", action="store_true")
    sim.add_argument("--estimate", action="store_true",
                     help="print how long the run would take (the trials still to do) and exit")
    sim.add_argument("--lcm-url", help="LCM URL (default: a private port of this run, so other rigs on "
                     "the machine cannot mix into the study's logs; --shared-bus for $LCM_DEFAULT_URL)")
    sim.add_argument("--shared-bus", action="store_true", help="use $LCM_DEFAULT_URL (e.g. to watch in a viewer)")
    sim.set_defaults(func=cmd_sim)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def _load(args):
    from hhr.config import ConfigError
    from hhr.studies import design, session
    path = design.find(args.study)
    try:
        st = design.load(path)
        tasks = [t.strip() for t in args.tasks.split(",")] if getattr(args, "tasks", None) else None
        return session.restrict(st, tasks, getattr(args, "participants", None))
    except (ConfigError, session.StudyError) as e:
        print(f"hhr study: {e}", file=sys.stderr)
        return None


def cmd_list(args) -> int:
    from hhr import REPO_ROOT
    from hhr.config import ConfigError
    from hhr.studies import design
    for path in sorted((REPO_ROOT / "config" / "studies").glob("*.toml")):
        try:
            st = design.load(path)
            print(f"{st.id:<20} ch. {st.chapter:<5} {st.participants:>3} participants  {len(st.orders)} orders  "
                  f"rig {st.rig}  {st.title}")
        except ConfigError as e:
            print(f"{path.stem:<20} BROKEN: {e}")
    return 0


def cmd_plan(args) -> int:
    st = _load(args)
    if st is None:
        return 2
    print(f"{st.id}: {len(st.conditions)} conditions, {st.counterbalance}: {len(st.orders)} orders; "
          f"{st.participants} participants")
    for i, o in enumerate(st.orders):
        print(f"  order {i}: {' -> '.join(st.condition_label(c) for c in o)}")
    if args.participant is not None:
        for t in st.plan(args.participant):
            print(f"  trial {t.index:2d}  block {t.block}  {t.condition.label:<30} task {t.task.id:<12}"
                  f"{'  + TLX' if t.questionnaire else ''}")
    return 0


def cmd_run(args) -> int:
    from hhr.studies import session
    from hhr.studies.questionnaires import AnswerError
    st = _load(args)
    if st is None:
        return 2
    import os
    try:
        answers = None
        if args.answers == "viewer":
            answers = session.Answers("viewer", args.viewer or os.environ.get("HHR_VIEWER_URL")
                                      or "http://127.0.0.1:8765/")
        elif args.answers:
            answers = session.Answers("file", args.answers)
        from hhr.studies import eta, storage
        root = storage.study_root(args.root)
        state = storage.read_json(storage.participant_dir(root, st.id, args.participant) / "session.json", {}) or {}
        todo = [(args.participant, t) for t in st.plan(args.participant)
                if state.get("trials", {}).get(str(t.index), {}).get("status") != "done"]
        speed = args.speed if args.speed is not None else float(os.environ.get("HHR_SIM_SPEED", "1") or 1)
        prog = eta.Progress(st, todo, speed, root=root, echo=lambda m: print(m, file=sys.stderr, flush=True))
        prog.start()
        s = session.Session(st, args.participant, root=args.root, answers=answers, simulate=args.simulate,
                            speed=args.speed, lcm_url=args.lcm_url, resume_hint=run_resume_command(args),
                            on_trial=lambda p, t, w: prog.trial_done(p, t, w))
        return s.run(resume=args.resume)
    except (session.StudyError, AnswerError, RuntimeError) as e:
        print(f"hhr study: {e}", file=sys.stderr)
        return 2


def cmd_report(args) -> int:
    from hhr.studies import report
    st = _load(args)
    if st is None:
        return 2
    path = report.build(st, args.root, args.out, progress=not args.no_progress)
    print(f"hhr study: report in {path}")
    return 0


def run_resume_command(args) -> str:
    """The `hhr study run` command line that continues this session (same options, --resume)."""
    import shlex
    words = ["./hhr", "study", "run", args.study, "--participant", str(args.participant)]
    for opt, val in (("--root", args.root), ("--tasks", args.tasks), ("--participants", args.participants),
                     ("--answers", args.answers), ("--viewer", args.viewer), ("--speed", args.speed),
                     ("--lcm-url", args.lcm_url)):
        if val is not None:
            words += [opt, str(val)]
    if args.simulate:
        words.append("--simulate")
    return shlex.join(words + ["--resume"])


def rerun_command(args) -> str:
    """The `hhr study sim` command line that continues this run (same options, no --fresh)."""
    import shlex
    words = ["./hhr", "study", "sim", args.study]
    for opt, val in (("--root", args.root), ("--tasks", args.tasks), ("--participants", args.participants),
                     ("--speed", args.speed), ("--lcm-url", args.lcm_url)):
        if val is not None:
            words += [opt, str(val)]
    if args.shared_bus:
        words.append("--shared-bus")
    if args.no_report:
        words.append("--no-report")
    return shlex.join(words)


def cmd_sim(args) -> int:
    from hhr.studies import report, session, storage
    st = _load(args)
    if st is None:
        return 2
    problems = session.rig_problems(st)
    if problems:
        print(f"hhr study sim: study {st.id} cannot run: its rig is not here yet:\n  " + "\n  ".join(problems),
              file=sys.stderr)
        return 2
    root = storage.study_root(args.root)
    url = args.lcm_url
    if url is None and not args.shared_bus:
        import os
        # a private port below the ephemeral range (32768+) and the test suite's (10000-30200)
        url = f"udpm://239.255.76.67:{30300 + os.getpid() % 2400}?ttl=0&recv_buf_size=4194304"
    if args.fresh:
        import shutil
        for _, pdir in storage.participants(root, st.id):
            if (storage.read_json(pdir / "participant.json") or {}).get("simulated"):
                shutil.rmtree(pdir)
    speed = args.speed if args.speed is not None else float(st.simulation.get("speed", 0.0))
    from hhr.studies import eta
    todo = []
    for n in range(st.participants):
        state = storage.read_json(storage.participant_dir(root, st.id, n) / "session.json", {}) or {}
        todo += [(n, t) for t in st.plan(n) if state.get("trials", {}).get(str(t.index), {}).get("status") != "done"]
    prog = eta.Progress(st, todo, speed, root=root, echo=lambda m: print(m, file=sys.stderr, flush=True))
    prog.start()
    if args.estimate:
        return 0
    hint = rerun_command(args)
    for n in range(st.participants):
        pdir = storage.participant_dir(root, st.id, n)
        try:
            s = session.Session(st, n, root=root, simulate=True, speed=speed, lcm_url=url, resume_hint=hint,
                                on_trial=lambda p, t, w: prog.trial_done(p, t, w))
            rc = s.run(resume=True)
        except session.StudyError as e:
            print(f"hhr study sim: {e}", file=sys.stderr)
            return 2
        if rc != 0:
            print(f"hhr study sim: participant {n} stopped (exit {rc}); data in {pdir}; to continue: {hint}",
                  file=sys.stderr)
            return rc
    if not args.no_report:
        path = report.build(st, root)
        print(f"hhr study sim: report in {path}")
    return 0
