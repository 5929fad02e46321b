"""The world waits for the rig: its clock starts once the named processes have reported.

A rig's consumers (the logger, the viewer) must be subscribed before the world
publishes, or they miss the first messages; a fixed pause in the procman script
is a guess, too short on a loaded machine and wasted on a quiet one. Every
process publishes its first RIG_STATUS only after it has subscribed to its
inputs (docs/architecture.md, Processes), so a process's own report says it is
listening. ``ReadyWait`` listens to RIG_STATUS until each named process has
reported itself (``reporter == process``: the rig runner's reports on a command
it started say the process exists, not that it has subscribed), on this rig
(``$HHR_RIG``, when both it and the report name one), or until ``timeout_s``:
then the world starts anyway and says so (stderr, and the caller's counters).

A named process that fails before it listens (a viewer whose port is taken) is not
waited for either: a RIG_STATUS that says it FAILED or EXITED, its own last report or
the runner's on its command, ends the wait for it (``failed``, said on stderr), so
the world does not stand still for the timeout because of a process that cannot come.

Only a process that reports before it has any input can be named: hhr-logger
and hhr-viewer report on the wall clock; the estimator, the paint model and the
planners report on bus time, that is once the world runs.

Under ``hhr rig run`` the runner names the commands of the config it runs in
``$HHR_RIG_COMMANDS``: a named process not among them is not waited for (a test
that runs a subset of a rig). Under the real procman the variable is unset; the
sheriff's PM_ORDERS say instead which commands it runs: a named command that its
orders list as not running (never started, ``desired_runid`` 0, or stopped,
``force_quit``) is not waited for, so a rig started without its view group does
not stand still for the timeout. Only the orders of a sheriff that also orders
this process's own command (``$HHR_PROCESS``) count: another rig's sheriff on the
same bus is not ours. A command the orders do not name is waited for: its
deputy's orders may not have been heard yet.
"""
from __future__ import annotations

import os
import sys
import time
from typing import Callable

RIG_COMMANDS_ENV = "HHR_RIG_COMMANDS"
DEFAULT_TIMEOUT_S = 60.0   # a loaded machine may take tens of seconds to start the viewer
SAY_EVERY_S = 5.0          # how often the world says what it still waits for


def parse_names(text: str | None) -> list[str]:
    """``"logger,viewer"`` -> ``["logger", "viewer"]`` (commas or spaces; repeats once)."""
    out: list[str] = []
    for n in (text or "").replace(",", " ").split():
        if n not in out:
            out.append(n)
    return out


class ReadyWait:
    """Waits for ``names``' own RIG_STATUS on ``bus``; drive it with ``poll()`` while serving the bus."""

    def __init__(self, bus, names: list[str], timeout_s: float = DEFAULT_TIMEOUT_S, prog: str = "hhr-sim",
                 rig: str | None = None, rig_commands: str | None = None,
                 say: Callable[[str], None] | None = None, clock: Callable[[], float] = time.monotonic,
                 own_command: str | None = None):
        if timeout_s < 0:
            raise ValueError("the wait's timeout must be >= 0")
        self.bus, self.timeout_s, self.clock = bus, timeout_s, clock
        self.say = say or (lambda text: print(f"{prog}: {text}", file=sys.stderr, flush=True))
        self.rig = os.environ.get("HHR_RIG", "") if rig is None else rig
        listed = os.environ.get(RIG_COMMANDS_ENV) if rig_commands is None else rig_commands
        in_rig = None if listed is None else set(parse_names(listed))
        self.skipped = [n for n in names if in_rig is not None and n not in in_rig]
        self.waiting = [n for n in names if n not in self.skipped]
        self.heard: dict[str, float] = {}   # process -> seconds into the wait its report came
        self.failed: dict[str, str] = {}    # process -> what its FAILED / EXITED report said
        self.not_run: list[str] = []        # commands procman's sheriff does not run (PM_ORDERS)
        self.timed_out: list[str] = []
        self.t0 = clock()
        self.waited_s = 0.0
        self._next_say = self.t0 + SAY_EVERY_S
        self._sub = None
        self._orders_sub = None
        self.own_command = os.environ.get("HHR_PROCESS", "") if own_command is None else own_command
        self._sheriffs: set[str] = set()                  # sheriffs that order our own command
        self._orders: dict[tuple[str, str], dict] = {}    # (sheriff, deputy) -> command id -> cmd_desired_t
        if self.skipped:
            self.say(f"not waiting for {', '.join(self.skipped)}: not a command of this rig (${RIG_COMMANDS_ENV})")
        if self.waiting:
            from hhr.msgs import process_status_t
            self._sub = bus.subscribe("RIG_STATUS", process_status_t, self._on_status)
            if in_rig is None and self.own_command:   # not under hhr rig run: perhaps the real procman
                try:
                    from hhr import pm
                    self._orders_sub = bus.subscribe(pm.ORDERS, pm.orders_t, self._on_orders)
                except ImportError:   # no procman_lcm bindings (a tree without make build): no orders
                    pass
            self.say(f"waiting for {', '.join(self.waiting)} to report on RIG_STATUS (at most {timeout_s:g} s)")

    def _on_status(self, m) -> None:
        if self.rig and m.rig and m.rig != self.rig:   # another rig on the same bus
            return
        if m.process not in self.waiting:
            return
        if m.state in (m.STATE_FAILED, m.STATE_EXITED):   # it will not come: by itself, or the runner says
            self.waiting.remove(m.process)
            why = m.message or (f"exit code {m.exit_code}" if m.reporter != m.process else "")
            self.failed[m.process] = why
            who = "" if m.reporter == m.process else f" (the {m.reporter or 'runner'} says)"
            self.say(f"{m.process} {'failed' if m.state == m.STATE_FAILED else 'exited'}{who}"
                     f"{': ' + why if why else ''}; not waiting for it")
            return
        if m.reporter != m.process:   # the runner reporting on a command: it exists, not that it listens
            return
        self.waiting.remove(m.process)
        self.heard[m.process] = self.clock() - self.t0

    def _on_orders(self, m) -> None:
        cmds = {c.cmd.command_id: c for c in m.cmds}
        if self.own_command in cmds:
            self._sheriffs.add(m.sheriff_id)
        self._orders[(m.sheriff_id, m.deputy_id)] = cmds
        for (sheriff, _deputy), ordered in self._orders.items():
            if sheriff not in self._sheriffs:
                continue
            for name in [n for n in self.waiting if n in ordered]:
                c = ordered[name]
                if c.force_quit or c.desired_runid == 0:   # the deputy will not start it
                    self.waiting.remove(name)
                    self.not_run.append(name)
                    self.say(f"not waiting for {name}: procman's sheriff does not run it "
                             f"({'stopped' if c.force_quit else 'not started'}, PM_ORDERS)")

    @property
    def done(self) -> bool:
        return not self.waiting

    def poll(self) -> bool:
        """True once the wait is over: every named process reported, or the timeout passed (then
        ``timed_out`` names who did not, and it is said on stderr). Says on stderr every few
        seconds what it still waits for."""
        now = self.clock()
        if self.waiting and now - self.t0 >= self.timeout_s:
            self.timed_out, self.waiting = list(self.waiting), []
            self.say(f"TIMEOUT: no RIG_STATUS from {', '.join(self.timed_out)} in {self.timeout_s:g} s; "
                     f"starting without {'it' if len(self.timed_out) == 1 else 'them'}")
        elif self.waiting and now >= self._next_say:
            self._next_say = now + SAY_EVERY_S
            self.say(f"still waiting for {', '.join(self.waiting)} ({now - self.t0:.0f} s of {self.timeout_s:g} s)")
        if self.waiting:
            return False
        if self._orders_sub is not None:
            self.bus.unsubscribe(self._orders_sub)
            self._orders_sub = None
        if self._sub is not None:
            self.bus.unsubscribe(self._sub)
            self._sub = None
            self.waited_s = now - self.t0
            without = list(self.failed) + self.not_run
            if not self.timed_out and self.heard:
                self.say(f"{', '.join(self.heard)} reported after {self.waited_s:.1f} s; starting"
                         + (f" without {', '.join(without)}" if without else ""))
            elif not self.timed_out:
                self.say(f"starting without {', '.join(without)} after {self.waited_s:.1f} s")
        return True

    def message(self) -> str:
        """For the world's RIG_STATUS message: what it waits for, or whom it started without."""
        if self.waiting:
            return f"waiting for {', '.join(self.waiting)}"
        gone = [f"{n} (no RIG_STATUS in {self.timeout_s:g} s)" for n in self.timed_out]
        gone += [f"{n} ({why or 'it failed'})" for n, why in self.failed.items()]
        gone += [f"{n} (procman does not run it)" for n in self.not_run]
        return f"started without {', '.join(gone)}" if gone else ""


def names_from_args(args) -> list[str]:
    """The processes ``--wait-for`` names, with ``--wait-timeout`` checked (hhr.config.ConfigError
    naming it): what a simulator calls before it starts anything."""
    if args.wait_timeout < 0:
        from hhr.config import ConfigError
        raise ConfigError("--wait-timeout must be >= 0")
    return parse_names(args.wait_for)


def add_options(p, what: str = "the world's clock starts") -> None:
    """``--wait-for NAMES`` and ``--wait-timeout S`` on a simulator's parser."""
    p.add_argument("--wait-for", metavar="NAMES", default="",
                   help=f"processes (RIG_STATUS process names, the rig's command ids, comma-separated, e.g. "
                        f"logger,viewer) that must report on RIG_STATUS before {what}; a name that is not a "
                        f"command of the rig `hhr rig run` runs (${RIG_COMMANDS_ENV}) is skipped. Only "
                        f"processes that report before any input can be named (hhr-logger, hhr-viewer)")
    p.add_argument("--wait-timeout", type=float, default=DEFAULT_TIMEOUT_S, metavar="S",
                   help="start anyway after this many seconds of waiting, saying so on stderr "
                        "(default: %(default)s)")
