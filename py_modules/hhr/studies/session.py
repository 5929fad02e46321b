"""``hhr study run``: one participant's trials on the rig.

For each trial of the participant's plan: write the trial's world config and
environment into a fresh run folder, start the rig (its procman config, via
``hhr.rig.Runner``), publish ``TRIAL`` START once the rig's clock channel
ticks (stamped with that bus time), wait for the trial to end (the study's
``until_exit`` command exits, or ``max_trial_s``), publish STOP (or ABORT),
collect the questionnaire while the logger still records, publish
QUESTIONNAIRE, stop the rig. Every step is recorded in ``session.json`` (atomic
writes) so ``--resume`` continues where a crash stopped: finished trials are
kept, a trial cut off mid-run is redone in a fresh folder (the partial one is
kept as ``t<KK>.attempt<N>``), a questionnaire not yet answered is asked again.
"""
from __future__ import annotations

import dataclasses
import os
import re
import shutil
import signal
import struct
import sys
import time
import tomllib
from pathlib import Path
from typing import Callable

from hhr import REPO_ROOT
from hhr.studies import questionnaires as q
from hhr.studies import storage
from hhr.studies.design import Study, Trial, flatten
from hhr.studies.errors import StudyError
from hhr.studies.kinds import kind_of
from hhr.studies.participants import ParticipantModel, model_for, trial_seed

SETTLE_S = 0.3   # after STOP/QUESTIONNAIRE, before stopping the logger: it records what is in flight


def restrict(study: Study, tasks: list[str] | None = None, participants: int | None = None) -> Study:
    """The same study with a subset of its tasks and/or another participant count."""
    if tasks:
        unknown = [t for t in tasks if t not in {x.id for x in study.tasks}]
        if unknown:
            raise StudyError(f"study {study.id}: no task(s) {', '.join(unknown)} "
                             f"(have: {', '.join(t.id for t in study.tasks)})")
        if study.trials_layout == "paired" and len(tasks) != len(study.conditions):
            raise StudyError(f"study {study.id}: paired trials need one task per condition")
        study = dataclasses.replace(study, tasks=tuple(t for t in study.tasks if t.id in tasks))
    if participants is not None:
        if participants < 1:
            raise StudyError("--participants must be >= 1")
        study = dataclasses.replace(study, participants=participants)
    return study


def rig_problems(study: Study) -> list[str]:
    """What is missing for this study's rig: its procman config, or programs it needs."""
    from hhr.rig import ProcmanConfigError, load
    problems = []
    path_env = os.pathsep.join([str(REPO_ROOT / "build" / "bin"), str(Path(sys.executable).parent),
                                os.environ.get("PATH", "")])
    missing = [p for p in study.requires if not shutil.which(p, path=path_env)]
    if missing:
        problems.append(f"program(s) not built or not on PATH: {', '.join(missing)}")
    if study.sim_config and not (REPO_ROOT / study.sim_config).exists():
        problems.append(f"the world config {study.sim_config} is missing ([rig].sim_config)")
    path = REPO_ROOT / study.rig
    if not path.exists():
        return [f"the rig config {study.rig} is missing ([rig].config)"] + problems
    try:
        config = load(path)
    except ProcmanConfigError as e:
        return problems + [f"the rig config is broken: {e}"]
    from hhr.rig import check_config
    problems += [p for p in check_config(config, procman=False) if not any(f"'{m}'" in p for m in missing)]
    if study.until_exit and study.until_exit not in {c.id for c in config.commands}:
        problems.append(f"{study.rig} has no command {study.until_exit!r} ([rig].until_exit)")
    if study.script and study.script not in config.scripts:
        problems.append(f"{study.rig} has no script {study.script!r} ([rig].script)")
    return problems


# -- answers ----------------------------------------------------------------------
class Answers:
    """Where questionnaire answers come from: the terminal, a JSON file, a model, or a
    form in the viewer (mode "viewer", ``path`` = the viewer's control URL)."""

    def __init__(self, mode: str = "terminal", path: str | None = None, model: ParticipantModel | None = None,
                 read: Callable[[str], str] = input, write: Callable[[str], None] = print):
        self.mode, self.model, self.read, self.write = mode, model, read, write
        self.data: dict = {}
        self.path = path
        if mode == "file":
            import json
            try:
                self.data = json.loads(Path(self._path()).read_text())
            except (OSError, ValueError) as e:
                raise StudyError(f"--answers {path}: {e}") from None

    def _path(self) -> str:
        """The answers file, or the viewer's control URL."""
        if not self.path:
            raise StudyError(f"--answers {self.mode}: needs a file or the viewer's URL")
        return self.path

    def _model(self) -> ParticipantModel:
        if self.model is None:
            raise StudyError("answers from a model: the study has no simulated participant model")
        return self.model

    def tlx(self, study: Study, trial: Trial) -> dict:
        if self.mode == "model":
            ans = self._model().tlx_answer(study, trial)
        elif self.mode == "file":
            ans = self.data.get("tlx", {}).get(str(trial.index))
            if ans is None:
                raise StudyError(f"answers file: no tlx answer for trial {trial.index}")
        elif self.mode == "viewer":
            from hhr.studies.viewer_form import ask_study
            ans = ask_study(self._path(), "tlx", study, trial, write=self.write)
        else:
            self.write(f"\n--- questionnaire after trial {trial.index} ({trial.condition.label}, task {trial.task.id})")
            ans = q.ask_tlx(self.read, self.write)
        q.score_tlx(ans)   # validates (AnswerError names the item)
        return ans

    def survey(self, study: Study) -> dict:
        ans: dict | None
        if self.mode == "model":
            ans = self._model().survey_answer(study)
        elif self.mode == "file":
            ans = self.data.get("survey")
            if ans is None:
                raise StudyError("answers file: no survey answers")
        elif self.mode == "viewer":
            from hhr.studies.viewer_form import ask_study
            ans = ask_study(self._path(), "survey", study, write=self.write)
        else:
            self.write("\n--- end of the experiment: survey")
            ans = q.ask_survey(study.survey, self.read, self.write)
        return q.check_survey(study.survey, ans)


# -- the session ---------------------------------------------------------------------
class Session:
    def __init__(self, study: Study, participant: int, root: str | Path | None = None,
                 answers: Answers | None = None, simulate: bool = False, speed: float | None = None,
                 echo: Callable[[str], None] | None = None, lcm_url: str | None = None,
                 crash_after: int | None = None, resume_hint: str | None = None,
                 on_trial: Callable[[int, int, float], None] | None = None):
        self.study, self.participant = study, participant
        # the command that continues this session, printed when it stops (a command that works as printed)
        self.resume_hint = resume_hint or (f"./hhr study run {study.id} --participant {participant} --resume"
                                           + (" --simulate" if simulate else ""))
        self.on_trial = on_trial     # (participant, trial, wall seconds) after each finished trial
        if participant < 0 or participant >= study.participants:
            raise StudyError(f"participant {participant}: study {study.id} has participants 0..{study.participants - 1}")
        self.root = storage.study_root(root)
        self.dir = storage.participant_dir(self.root, study.id, participant)
        self.model = model_for(study, participant) if simulate else None
        self.answers = answers or Answers("model" if simulate else "terminal", model=self.model)
        self.speed = speed
        self.echo = echo or (lambda s: print(s, file=sys.stderr, flush=True))
        self.lcm_url = lcm_url
        # tests: die (os._exit) after this many trials, as a crash would (HHR_STUDY_CRASH_AFTER)
        env_crash = os.environ.get("HHR_STUDY_CRASH_AFTER")
        self.crash_after = crash_after if crash_after is not None else (int(env_crash) if env_crash else None)
        self.plan = study.plan(participant)
        self._stop = False

    # -- state --------------------------------------------------------------------
    @property
    def state_path(self) -> Path:
        return self.dir / "session.json"

    def _save(self, state):
        storage.write_json(self.state_path, state)

    def open(self, resume: bool) -> dict:
        state = storage.read_json(self.state_path)
        info = {"study": self.study.id, "study_file": self.study.path, "participant": self.participant,
                "tasks": [t.id for t in self.study.tasks], "participants": self.study.participants,
                "order": [c.label for c in self.study.order_for(self.participant)],
                "trials": [{"index": t.index, "condition": t.condition.label, "task": t.task.id, "block": t.block,
                            "questionnaire": t.questionnaire} for t in self.plan],
                "simulated": self.model is not None, "model": self.model.as_dict() if self.model else None}
        if state is not None:
            if not resume:
                raise StudyError(f"{self.dir} already holds participant {self.participant}'s session: "
                                 f"continue it with `{self.resume_hint}` (or use another --root)")
            old = storage.read_json(self.dir / "participant.json", {})
            for k in ("tasks", "order", "simulated"):
                if old.get(k) != info[k]:
                    raise StudyError(f"{self.dir}: the stored session was made with {k} = {old.get(k)!r}, "
                                     f"now {info[k]!r}: resume with the same options")
            return state
        self.dir.mkdir(parents=True, exist_ok=True)
        storage.write_json(self.dir / "participant.json", info)
        state = {"trials": {}, "survey": "pending" if self.study.survey else "none"}
        self._save(state)
        return state

    # -- running --------------------------------------------------------------------
    def run(self, resume: bool = False) -> int:
        problems = rig_problems(self.study)
        if problems:
            raise StudyError(f"study {self.study.id} cannot run on its rig:\n  " + "\n  ".join(problems))
        state = self.open(resume)
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            return self._run_all(state)
        except (KeyboardInterrupt, EOFError):
            self.echo(f"\nstudy: interrupted; finished trials and questionnaires are stored; to continue "
                      f"(this one asked again): {self.resume_hint}")
            return 130
        finally:
            for s, h in old.items():
                signal.signal(s, h)

    def _run_all(self, state: dict) -> int:
        done_now = 0
        for trial in self.plan:
            rec = state["trials"].get(str(trial.index), {})
            if rec.get("status") == "done":
                continue
            if rec.get("status") != "ran":
                self._run_trial(state, trial)
                if self._stop:
                    self.echo(f"study: stopped during trial {trial.index}; to continue (it is redone): "
                              f"{self.resume_hint}")
                    return 130
                rec = state["trials"][str(trial.index)]
                if rec["status"] == "aborted":
                    self.echo(f"study: trial {trial.index} aborted: {rec.get('detail', '')}")
                    return 1
            else:
                # the trial ran but its questionnaire was not stored: ask now (no rig running)
                self._questionnaire(state, trial, bus=None)
            done_now += 1
            if self.on_trial is not None:
                rec = state["trials"][str(trial.index)]
                self.on_trial(self.participant, trial.index, rec.get("ended_wall", time.time()) -
                              rec.get("started_wall", time.time()))
            if self.crash_after is not None and done_now >= self.crash_after:
                os._exit(99)     # simulate a crash (tests only)
        if state.get("survey") == "pending":
            prev = signal.signal(signal.SIGINT, signal.default_int_handler)
            try:
                ans = self.answers.survey(self.study)
            finally:
                signal.signal(signal.SIGINT, prev)
            storage.write_json(self.dir / "survey.json", ans)
            state["survey"] = "done"
            self._save(state)
        self.echo(f"study: participant {self.participant} of {self.study.id}: all {len(self.plan)} trials done "
                  f"({self.dir})")
        return 0

    def _on_signal(self, *_):
        self._stop = True

    def _trial_env(self, trial: Trial, run_dir: Path) -> tuple[dict, dict]:
        study = self.study
        kind = kind_of(study)
        speed_factor = self.model.speed_factor(study, trial) if self.model else 1.0
        kind_sim, kind_env = kind.setup(study, trial, speed_factor, self.model)
        nominal = {}
        for f, lv in trial.condition.levels:
            nominal.update(study.level_sim.get((f, lv), {}))
        nominal.update(trial.task.sim)
        # later entries win: the study's world, the condition and task, the hand path, the person
        sim_over = flatten(study.simulation.get("sim", {}))
        sim_over.update(nominal)
        sim_over.update(kind_sim)
        if self.model:
            sim_over.update(self.model.sim_overrides(study, trial, nominal))
        sim_over["seed"] = int(trial_seed(study.id, self.participant, trial.index))
        base = {}
        if study.sim_config:
            p = REPO_ROOT / study.sim_config
            if p.exists():
                base = tomllib.loads(p.read_text())
        sim_cfg = storage.merge_flat(base, sim_over)
        sim_path = run_dir / "sim.toml"
        storage.write_toml(sim_path, sim_cfg)
        env = dict(os.environ)
        if self.lcm_url:
            env["LCM_DEFAULT_URL"] = self.lcm_url
        env.update({"HHR_STUDY": study.id, "HHR_PARTICIPANT": str(self.participant), "HHR_TRIAL": str(trial.index),
                    "HHR_CONDITION": trial.condition.label, "HHR_TASK": trial.task.id,
                    "HHR_TRIAL_SIM": str(sim_path)})
        parts = [study.level_env.get((f, lv), {}) for f, lv in trial.condition.levels] + [trial.task.env, kind_env]
        set_here: set[str] = set()
        for part in parts:
            for k, v in part.items():
                if k in study.append_env and k in set_here:
                    env[k] = f"{env[k]} {v}"      # e.g. planner options from a level and from the task
                else:
                    env[k] = v
                set_here.add(k)
        if self.speed is not None:
            env["HHR_SIM_SPEED"] = str(self.speed)
        return env, {"speed_factor": speed_factor}

    def _event(self, bus, trial: Trial, event: int, utime: int, detail: str = ""):
        from hhr.msgs import trial_event2_t
        m = trial_event2_t()
        m.utime, m.study, m.participant, m.trial = int(utime), self.study.id, self.participant, trial.index
        m.condition, m.task, m.event, m.detail = trial.condition.label, trial.task.id, event, detail
        bus.publish("TRIAL", m)

    def _run_trial(self, state: dict, trial: Trial):
        from hhr.bus import Bus
        from hhr.msgs import trial_event2_t as E
        from hhr.rig import Runner
        key = str(trial.index)
        rec = state["trials"].get(key, {})
        run_dir = storage.trial_dir(self.dir, trial.index)
        attempt = int(rec.get("attempt", 0)) + 1
        if run_dir.exists():
            # a partial earlier attempt: keep it, start clean
            run_dir.rename(run_dir.with_name(f"{run_dir.name}.attempt{attempt - 1}"))
        run_dir.mkdir(parents=True)
        env, extra = self._trial_env(trial, run_dir)
        rec = {"status": "started", "attempt": attempt, "dir": run_dir.name, "condition": trial.condition.label,
               "task": trial.task.id, "block": trial.block, "questionnaire": trial.questionnaire,
               "started_wall": time.time(), **extra}
        state["trials"][key] = rec
        self._save(state)
        self.echo(f"study: {self.study.id} p{self.participant:02d} trial {trial.index}/{len(self.plan) - 1}: "
                  f"{trial.condition.label}, task {trial.task.id} -> {run_dir}")

        bus = Bus(env.get("LCM_DEFAULT_URL"), name="hhr study")
        clock = {"first": None, "last": None}

        def on_clock(_ch, data):
            if len(data) >= 16:
                u = struct.unpack(">q", data[8:16])[0]
                if clock["first"] is None:
                    clock["first"] = u
                clock["last"] = u
        sub = bus.lc.subscribe(self.study.clock_channel, on_clock)
        sub.set_queue_capacity(10000)
        kind = kind_of(self.study)
        task_done = {"utime": None}
        done_sub = None
        if hasattr(kind, "done_channel"):
            from hhr import msgs as _msgs

            def on_done(m):
                if task_done["utime"] is None and kind.is_done(m):
                    task_done["utime"] = m.utime
            done_ch = kind.done_channel(self.study)
            done_sub = bus.subscribe(done_ch, getattr(_msgs, kind.done_type), on_done)

        log = open(run_dir / "runner.log", "a")
        config = trial_config(self.study, env)
        if self.model is not None:
            config = without_commands(config, self.study.simulation.get("leave_out", []))
        def echo(line: str) -> None:
            log.write(line + "\n")
            log.flush()
        runner = Runner(config, run_dir, env=env, bus=bus, echo=echo, rig=Path(self.study.rig).stem)
        runner.begin(self.study.script or None)
        t_end = time.monotonic() + self.study.max_trial_s
        started = False
        outcome, detail = E.EVENT_STOP, ""
        try:
            while True:
                runner.step()
                # everything waiting (bounded): a 1 kHz clock channel on a rig faster
                # than real time must not queue up behind runner.step()
                if bus.handle(0.02):
                    for _ in range(5000):
                        if not bus.handle(0):
                            break
                if not started and clock["first"] is not None:
                    self._event(bus, trial, E.EVENT_START, clock["first"])
                    started = True
                    rec["start_utime"] = clock["first"]
                    self._save(state)
                if self._stop:
                    outcome, detail = E.EVENT_ABORT, "stopped by the experimenter (signal)"
                    break
                if task_done["utime"] is not None:
                    detail = "task done"
                    break
                ue = self.study.until_exit
                if ue and (rc := runner.exit_code(ue)) is not None:
                    if rc != 0:
                        outcome, detail = E.EVENT_ABORT, f"{ue} exited with code {rc}"
                    break
                failed = [p.cmd.id for p in runner.procs.values() if p.state == "failed" and p.want_running
                          and not p.cmd.auto_respawn]
                if failed and (not ue or ue not in failed):
                    outcome, detail = E.EVENT_ABORT, f"rig command(s) failed: {', '.join(failed)}"
                    break
                if time.monotonic() >= t_end:
                    if ue:
                        outcome, detail = E.EVENT_ABORT, f"no end within max_trial_s = {self.study.max_trial_s}"
                    break
            bus.drain(0.05)
            if clock["first"] is None:
                outcome = E.EVENT_ABORT
                detail = detail or f"no {self.study.clock_channel} message heard from the rig"
            stop_u = clock["last"] if clock["last"] is not None else 0
            if not started and clock["first"] is not None:
                self._event(bus, trial, E.EVENT_START, clock["first"])
                rec["start_utime"] = clock["first"]
            self._event(bus, trial, outcome, stop_u, detail)
            rec["stop_utime"] = stop_u
            rec["ended_wall"] = time.time()
            if outcome == E.EVENT_ABORT:
                rec["status"], rec["detail"] = "aborted", detail
                self._save(state)
                time.sleep(SETTLE_S)
                return
            rec["status"] = "ran"
            self._save(state)
            self._questionnaire(state, trial, bus=bus, utime=stop_u)
            time.sleep(SETTLE_S)
        finally:
            runner.stop_all()
            bus.unsubscribe(sub)
            if done_sub is not None:
                bus.unsubscribe(done_sub)
            log.close()

    def _questionnaire(self, state: dict, trial: Trial, bus=None, utime: int = 0):
        from hhr.msgs import trial_event2_t as E
        rec = state["trials"][str(trial.index)]
        if trial.questionnaire:
            # Ctrl-C while answering must interrupt the prompt (the trial stays "ran",
            # so --resume asks again), not just set the stop flag
            prev = signal.signal(signal.SIGINT, signal.default_int_handler)
            try:
                ans = self.answers.tlx(self.study, trial)
            finally:
                signal.signal(signal.SIGINT, prev)
            storage.write_json(self.dir / rec["dir"] / "answers.json", {"tlx": ans})
            if bus is not None:
                self._event(bus, trial, E.EVENT_QUESTIONNAIRE, utime or rec.get("stop_utime", 0), "tlx")
        rec["status"] = "done"
        self._save(state)


_CONFIG_ARG = re.compile(r"(--config[ =])(\S+)")


def trial_config(study, env: dict):
    """The rig config a trial runs: its sim pointed at the trial's world, and the
    options of ``[rig].args_env`` appended to their commands' exec strings (options
    ride on the trial's config, not on the environment, so the rig's procman file
    runs unchanged under procman; docs/rigs.md)."""
    from hhr.rig import load, with_args
    config = with_trial_world(load(REPO_ROOT / study.rig), study.sim_command, env["HHR_TRIAL_SIM"])
    return with_args(config, {cmd: env[key] for cmd, key in study.args_env.items() if env.get(key)})


def with_trial_world(config, sim_command: str, world_path: str):
    """The rig config with command ``sim_command``'s ``--config PATH`` pointing at
    the trial's world file, so a rig needs no change to run a study's trials
    (its procman file stays as it is; the trial's world = its world + overrides)."""
    if not sim_command:
        return config
    cmds = []
    found = False
    for c in config.commands:
        if c.id == sim_command:
            if not _CONFIG_ARG.search(c.exec):
                raise StudyError(f"{config.path}: command {sim_command!r} has no --config PATH to point at the "
                                 f"trial's world ([rig].sim_command)")
            c = dataclasses.replace(c, exec=_CONFIG_ARG.sub(lambda m: m.group(1) + world_path, c.exec, count=1))
            found = True
        cmds.append(c)
    if not found:
        raise StudyError(f"{config.path}: no command {sim_command!r} ([rig].sim_command)")
    return dataclasses.replace(config, commands=cmds)


def without_commands(config, ids):
    """The rig config without the commands ``ids``: what a simulated participant
    does not need (``[simulation].leave_out``, e.g. the drawing rig's viewer, which
    only a person looks at). Script steps naming them then select nothing; a rig
    without such a command (a stand-in rig) has nothing to leave out."""
    ids = set(ids)
    return dataclasses.replace(config, commands=[c for c in config.commands if c.id not in ids])
