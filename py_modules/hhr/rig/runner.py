"""Run a procman config on this machine without procman (lone-ranger mode).

Starts each command as a child process with its stdout/stderr in the run's
folder, respawns the ones marked ``auto_respawn``, runs a config script if
asked, shows a status table, reports every command on ``RIG_STATUS`` once a
second, and stops everything in reverse start order on Ctrl-C, at ``--for``,
or when a chosen command exits: the command's ``stop_signal`` first, SIGKILL
after ``stop_time_allowed``.

A runner that is killed outright (SIGKILL, a crash) cannot stop anything, so
each command is started with a parent-death signal (``setpriv --pdeathsig
TERM``, util-linux): when the runner dies, its commands get SIGTERM and stop
as on Ctrl-C, as a procman deputy's children lose their terminal (and get
SIGHUP) when the deputy dies. Nothing of a rig, actuator bridges included,
outlives the process that supervises it.
"""
from __future__ import annotations

import dataclasses
import datetime
import os
import shutil
import signal
import sys
import time
from pathlib import Path
from typing import Callable, Iterator

import psutil

from hhr import REPO_ROOT
from hhr.rig.procman_config import Action, Command, Config, dropped_final_word, separate_args  # noqa: F401 (re-exported)

# procman's deputy (procman_deputy.cpp): the first respawn after 10 ms; each start less
# than 1 s after the previous one doubles the delay, up to 1 s; a longer run halves it
# once per second it lasted, down to 10 ms again.
RESPAWN_MIN_MS = 10
RESPAWN_MAX_MS = 1000


def next_backoff_ms(backoff_ms: int, since_last_start_ms: float | None) -> int:
    """The deputy's respawn delay after a start ``since_last_start_ms`` after the
    previous one (None: the first start): doubled up to 1 s if that was under 1 s,
    else halved once per whole second, down to 10 ms."""
    if since_last_start_ms is not None and since_last_start_ms < RESPAWN_MAX_MS:
        return min(RESPAWN_MAX_MS, backoff_ms * 2)
    shift = 64 if since_last_start_ms is None else min(64, int(since_last_start_ms // RESPAWN_MAX_MS))
    return max(RESPAWN_MIN_MS, backoff_ms >> shift)


def _valid_var_char(c: str, k: int) -> bool:
    return c.isascii() and (c.isalpha() or c == "_" or (k > 0 and c.isdigit()))


def expand_variables(word: str, env: dict[str, str]) -> str:
    """``$NAME`` and ``${NAME}`` in one word, as the deputy's VariableExpander does:
    an unset name (or a malformed ``${``) stays as written; a backslash swallows the
    character after it (the deputy's quirk: ``\\x`` becomes ``\\``)."""
    out: list[str] = []
    n, pos = len(word), 0
    while pos < n:
        c = word[pos]
        pos += 1
        if c == "\\":
            if pos < n:
                pos += 1
            out.append("\\")
            continue
        if c != "$":
            out.append(c)
            continue
        start = pos                    # just after the '$'
        if pos >= n:
            out.append("$")
            break
        braces = word[pos] == "{"
        if braces:
            pos += 1
        name_start = pos
        while pos < n and _valid_var_char(word[pos], pos - name_start):
            pos += 1
        name = word[name_start:pos]
        ok = True
        if braces:
            if pos < n and word[pos] == "}":
                pos += 1
            else:
                ok = False
                pos = min(pos + 1, n)  # the deputy consumed the character it checked
        ok = ok and bool(name) and name in env
        out.append(env[name] if ok else word[start - 1:pos])
    return "".join(out)


def expand_exec(exec_str: str, env: dict[str, str]) -> tuple[list[str], dict[str, str]]:
    """argv and environment of a command as procman's deputy builds them: split into
    words first; leading words with a ``=`` set the child's environment (not
    expanded); every other word has ``$VAR``/``${VAR}`` replaced from ``env`` (the
    deputy's own environment, without those leading assignments). An unset variable
    stays literal, an empty one leaves an empty argument, a value with spaces stays
    one argument."""
    args = separate_args(exec_str)
    child_env = dict(env)
    k = 0
    while k < len(args) and "=" in args[k]:
        name, value = args[k].split("=", 1)
        child_env[name] = value
        k += 1
    return [expand_variables(w, env) for w in args[k:]], child_env


def parent_death_prefix() -> list[str]:
    """The words that make a command get SIGTERM when the runner dies (``setpriv --pdeathsig``,
    which sets it and execs the command: same pid, nothing in between), or [] where this
    machine has no setpriv (the runner then says so once)."""
    exe = shutil.which("setpriv")
    return [exe, "--pdeathsig", "TERM", "--"] if exe else []


def executable(name: str, path: str) -> str:
    """``name`` as exec would find it (PATH, or relative to the repository, where commands run),
    raising what Popen raises when it cannot: a command started through setpriv must still fail
    here, in the runner, with the runner's message, not inside setpriv."""
    import errno
    if "/" in name:
        full = str(name if os.path.isabs(name) else REPO_ROOT / name)
        if not os.path.exists(full):
            raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), name)
        if os.path.isdir(full) or not os.access(full, os.X_OK):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), name)
        return full
    found = shutil.which(name, path=path)
    if found is None:
        raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), name)
    return found


def new_run_dir(rig: str, root: Path | None = None) -> Path:
    root = root or Path(os.environ.get("HHR_LOG_ROOT", REPO_ROOT / "logs"))
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    path = root / f"{rig}-{stamp}"
    k = 1
    while path.exists():
        path = root / f"{rig}-{stamp}-{k}"
        k += 1
    path.mkdir(parents=True)
    return path


def stderr_tail(path: Path, lines: int = 8, max_bytes: int = 8192) -> str:
    """The last ``lines`` lines of a command's stderr file, indented for the
    runner's report ("" if there are none): a failure says why where the user
    looks, not only which file to open."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - max_bytes))
            text = f.read().decode("utf-8", "replace")
    except OSError:
        return ""
    tail = [ln for ln in text.splitlines() if ln.strip()][-lines:]
    return "".join(f"\n    | {ln}" for ln in tail)


STATES = ("stopped", "starting", "running", "exited", "failed", "stopping")


@dataclasses.dataclass
class Proc:
    cmd: Command
    state: str = "stopped"
    want_running: bool = False
    popen: object | None = None
    pid: int = 0
    restarts: int = 0
    exit_code: int | None = None
    started_at: float = 0.0
    kill_at: float | None = None
    respawn_at: float | None = None
    respawn_backoff_ms: int = RESPAWN_MIN_MS
    last_start: float = 0.0    # time.monotonic() of the last start, 0: never started
    warned: bool = False
    message: str = ""
    ps: psutil.Process | None = None
    cpu_pct: float = 0.0
    rss_mb: float = 0.0


class Runner:
    """Owns the processes of one rig run. Drive it with ``run()``."""

    def __init__(self, config: Config, run_dir: Path, env: dict[str, str] | None = None,
                 bus=None, echo: Callable[[str], None] | None = None, rig: str | None = None):
        self.config = config
        self._death_prefix: list[str] | None = None   # parent_death_prefix(), found at the first start
        self.rig = rig or Path(config.path).stem
        self.run_dir = Path(run_dir)
        self.bus = bus
        self.echo = echo or (lambda s: print(s, file=sys.stderr, flush=True))
        base = dict(os.environ if env is None else env)
        path_extra = [str(REPO_ROOT / "build" / "bin"), str(Path(sys.executable).parent)]
        base["PATH"] = os.pathsep.join(path_extra + [base.get("PATH", "")])
        base["HHR_RUN_DIR"] = str(self.run_dir)
        base["HHR_RIG"] = self.rig
        # the commands of this run's config (a test may run a subset): a simulator told to wait for
        # processes (hhr-sim --wait-for) waits only for those that are here (hhr.sim.ready)
        base["HHR_RIG_COMMANDS"] = ",".join(c.id for c in config.commands)
        base.setdefault("PYTHONUNBUFFERED", "1")
        from hhr.bus import DEFAULT_URL
        base.setdefault("LCM_DEFAULT_URL", DEFAULT_URL)
        self.env = base
        self.procs = {c.id: Proc(c) for c in config.commands}
        self.start_order: list[str] = []
        self._stop_requested = False
        self.stop_signal: int | None = None   # the signal (Ctrl-C, SIGTERM) that stopped the last run(), if one did
        self._next_status = 0.0

    # -- one command ------------------------------------------------------
    def start(self, cid: str):
        p = self.procs[cid]
        p.want_running = True
        if p.state in ("running", "starting"):
            return
        self._spawn(p)

    def _spawn(self, p: Proc):
        args, env = expand_exec(p.cmd.exec, dict(self.env, HHR_PROCESS=p.cmd.id))
        if not p.warned:
            p.warned = True
            if (w := dropped_final_word(p.cmd.exec)) is not None:
                self.echo(f"[rig] {p.cmd.id}: WARNING: procman's deputy drops the final one-character word "
                          f"{w!r} of this exec (its bug), and so does this runner: quote it (\"{w}\") "
                          "or end the exec with a longer word")
        p.respawn_at = None
        # The deputy's backoff, updated at each start from the time since the previous one.
        now = time.monotonic()
        p.respawn_backoff_ms = next_backoff_ms(p.respawn_backoff_ms,
                                               (now - p.last_start) * 1000 if p.last_start else None)
        p.last_start = now
        if cid_order := [c for c in self.start_order if c != p.cmd.id]:
            self.start_order = cid_order
        self.start_order.append(p.cmd.id)
        out = open(self.run_dir / f"{p.cmd.id}.stdout", "ab")
        err = open(self.run_dir / f"{p.cmd.id}.stderr", "ab")
        if self._death_prefix is None:
            self._death_prefix = parent_death_prefix()
            if not self._death_prefix:
                self.echo("[rig] WARNING: no setpriv (util-linux) on PATH: if this runner is killed, "
                          "the commands it started keep running")
        try:
            import subprocess
            if self._death_prefix and args:
                args = [executable(args[0], env.get("PATH", "")), *args[1:]]   # its errors as Popen's
            p.popen = subprocess.Popen(self._death_prefix + args if args else args, stdout=out, stderr=err,
                                       stdin=subprocess.DEVNULL, env=env, cwd=REPO_ROOT, start_new_session=True)
        except (FileNotFoundError, PermissionError, OSError) as e:
            p.state, p.pid, p.popen = "failed", 0, None
            what = args[0] if args else "(empty exec)"
            p.message = f"cannot start {what!r}: {e.strerror or e}"
            p.exit_code = 127
            self.echo(f"[rig] {p.cmd.id}: FAILED: {p.message}")
            if p.cmd.auto_respawn:
                self._schedule_respawn(p)
            return
        finally:
            out.close()
            err.close()
        p.pid = p.popen.pid
        p.state = "running"
        p.started_at = time.monotonic()
        p.exit_code = None
        p.kill_at = None
        try:
            p.ps = psutil.Process(p.pid)
            p.ps.cpu_percent(None)
        except psutil.Error:
            p.ps = None
        self.echo(f"[rig] {p.cmd.id}: started (pid {p.pid}): {p.cmd.exec}")

    def stop(self, cid: str):
        p = self.procs[cid]
        p.want_running = False
        p.respawn_at = None
        if p.popen is None or p.state not in ("running", "starting"):
            if p.state == "failed" or p.state == "exited":
                return
            p.state = "stopped"
            return
        try:
            os.killpg(p.pid, p.cmd.stop_signal)
        except ProcessLookupError:
            pass
        p.state = "stopping"
        p.kill_at = time.monotonic() + p.cmd.stop_time_allowed

    def _schedule_respawn(self, p: Proc):
        p.respawn_at = time.monotonic() + p.respawn_backoff_ms / 1000

    def poll(self):
        """Reap exits, respawn, escalate overdue stops to SIGKILL."""
        now = time.monotonic()
        for p in self.procs.values():
            if p.popen is not None:
                rc = p.popen.poll()
                if rc is not None:
                    p.popen = None
                    p.exit_code = rc
                    if p.state == "stopping" or not p.want_running:
                        p.state = "stopped"
                    else:
                        p.state = "exited" if rc == 0 else "failed"
                        p.message = f"exited with code {rc}" if rc >= 0 else f"killed by signal {-rc}"
                        err = self.run_dir / f"{p.cmd.id}.stderr"
                        self.echo(f"[rig] {p.cmd.id}: {p.message} (see {err})"
                                  + (stderr_tail(err) if rc != 0 else ""))
                        if p.cmd.auto_respawn and p.want_running:
                            self._schedule_respawn(p)
                elif p.kill_at is not None and now > p.kill_at:
                    try:
                        os.killpg(p.pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
                    p.message = f"did not stop within {p.cmd.stop_time_allowed} s: killed"
                    self.echo(f"[rig] {p.cmd.id}: {p.message}")
                    p.kill_at = None
            if p.respawn_at is not None and now >= p.respawn_at and p.want_running:
                p.restarts += 1
                self.echo(f"[rig] {p.cmd.id}: respawning (restart {p.restarts})")
                self._spawn(p)

    # -- status -----------------------------------------------------------
    def sample_usage(self):
        for p in self.procs.values():
            if p.ps is not None and p.state == "running":
                try:
                    p.cpu_pct = p.ps.cpu_percent(None)
                    p.rss_mb = p.ps.memory_info().rss / 2**20
                except psutil.Error:
                    p.ps = None

    def publish_status(self):
        if self.bus is None:
            return
        from hhr.msgs import process_status_t as T
        codes = {"stopped": T.STATE_STOPPED, "starting": T.STATE_STARTING, "running": T.STATE_RUNNING,
                 "exited": T.STATE_EXITED, "failed": T.STATE_FAILED, "stopping": T.STATE_STOPPING}
        now_us = int(time.time() * 1e6)
        for p in self.procs.values():
            m = T()
            m.utime, m.rig, m.process, m.host, m.reporter = now_us, self.rig, p.cmd.id, p.cmd.deputy, "runner"
            m.state, m.pid, m.restarts = codes[p.state], p.pid if p.popen else 0, p.restarts
            m.exit_code = p.exit_code if p.exit_code is not None else 0
            m.cpu_pct, m.rss_mb = p.cpu_pct, p.rss_mb
            m.uptime_s = time.monotonic() - p.started_at if p.popen else 0.0
            m.message = p.message
            m.n_counters, m.counter_name, m.counter_value = 0, [], []
            self.bus.publish("RIG_STATUS", m)

    def table(self) -> str:
        rows = [f"{'command':<20} {'state':<9} {'pid':>7} {'restarts':>8} {'cpu%':>6} {'MiB':>7}  message"]
        for p in self.procs.values():
            rows.append(f"{p.cmd.id:<20} {p.state:<9} {p.pid if p.popen else '':>7} {p.restarts:>8} "
                        f"{p.cpu_pct:>6.1f} {p.rss_mb:>7.1f}  {p.message}")
        return "\n".join(rows)

    # -- scripts ----------------------------------------------------------
    def _status_of(self, ident_type: str, ident: str) -> str:
        procs = [self.procs[c.id] for c in self.config.select(ident_type, ident)]
        if not procs:
            # a group a study left empty (without_commands): any wait on it holds
            return "empty"
        if all(p.state == "running" for p in procs):
            return "running"
        if all(p.state in ("stopped", "exited", "failed") for p in procs):
            return "stopped"
        return "changing"

    def script_steps(self, name: str) -> Iterator[Callable[[], bool]]:
        """Yield a condition per blocking step; the caller polls until it holds."""
        for a in self.config.scripts[name].actions:
            yield from self._action(a)

    def _action(self, a: Action) -> Iterator[Callable[[], bool]]:
        if a.kind in ("start", "stop", "restart"):
            cmds = self.config.select(a.ident_type, a.ident)
            if a.kind in ("stop", "restart"):
                for c in reversed(cmds):
                    self.stop(c.id)
                if a.kind == "restart":
                    yield lambda: self._status_of(a.ident_type, a.ident) in ("stopped", "empty")
            if a.kind in ("start", "restart"):
                for c in cmds:
                    self.start(c.id)
            if a.wait:
                yield lambda: self._status_of(a.ident_type, a.ident) in (a.wait, "empty")
        elif a.kind == "wait_ms":
            t_end = time.monotonic() + a.ms / 1000
            yield lambda: time.monotonic() >= t_end
        elif a.kind == "wait_status":
            yield lambda: self._status_of(a.ident_type, a.ident) in (a.wait, "empty")
        elif a.kind == "run_script":
            yield from self.script_steps(a.ident)

    # -- the whole run ----------------------------------------------------
    def request_stop(self, signum=None, _frame=None):
        self._stop_requested = True
        if signum is not None:
            # a caller running several rigs in a row (the demo, a bench) must stop there too, not go
            # on to the next one: run() returns as before, and this says why it did
            self.stop_signal = signum

    def begin(self, script: str | None = None):
        """Start the run: every command, or the first steps of ``script``."""
        self._steps = self.script_steps(script) if script else None
        self._waiting: Callable[[], bool] | None = None
        if self._steps is None:
            for c in self.config.commands:
                self.start(c.id)
        self.step()

    def step(self):
        """One turn of the run: reap/respawn/escalate, advance the script past every
        step whose wait is over, and report status once a second."""
        self.poll()
        while self._steps is not None and (self._waiting is None or self._waiting()):
            self._waiting = next(self._steps, None)
            if self._waiting is None:
                self._steps = None
        now = time.monotonic()
        if now >= self._next_status:
            self._next_status = now + 1.0
            self.sample_usage()
            self.publish_status()

    def exit_code(self, cid: str) -> int | None:
        """The exit code of a command that has exited for good (not about to respawn), else None."""
        p = self.procs[cid]
        if p.popen is None and p.respawn_at is None and p.exit_code is not None:
            return p.exit_code
        return None

    def run(self, script: str | None = None, for_s: float | None = None, until_exit: str | None = None,
            on_tick: Callable[["Runner"], None] | None = None, tick_s: float = 0.1) -> int:
        """Run until Ctrl-C, ``for_s`` wall seconds, or ``until_exit`` exits; returns an exit code."""
        self.stop_signal = None
        old = {s: signal.signal(s, self.request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
        t_end = time.monotonic() + for_s if for_s else None
        try:
            self.begin(script)
            while not self._stop_requested:
                self.step()
                if until_exit is not None and self.exit_code(until_exit) is not None:
                    break
                if t_end is not None and time.monotonic() >= t_end:
                    break
                if on_tick:
                    on_tick(self)
                time.sleep(tick_s)
        finally:
            self.stop_all()
            for s, h in old.items():
                signal.signal(s, h)
        if until_exit is not None:
            rc = self.procs[until_exit].exit_code
            return 0 if rc == 0 else 1
        failed = [p for p in self.procs.values() if p.state == "failed" and p.want_running]
        return 1 if failed else 0

    def stop_all(self):
        """Stop in reverse start order, each within its stop_time_allowed, then SIGKILL."""
        for cid in reversed(self.start_order):
            p = self.procs[cid]
            if p.popen is None:
                continue
            self.stop(cid)
            while p.popen is not None:
                self.poll()
                time.sleep(0.02)
            self.echo(f"[rig] {cid}: stopped")
        self.publish_status()
