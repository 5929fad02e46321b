"""The skeleton of every Python main: the twin of c_modules' ``hhr/process.hpp``.

A program's ``main`` is three lines: its options (``parser``: ``--config``,
``--set KEY=VALUE``, ``--lcm-url`` and its own), and ``main(prog, parser, run,
argv)``, which calls ``run(proc, args)`` and turns the two failures every
process has into the exit codes every main shares (the same as the C++ mains'):

* ``EXIT_CONFIG_ERROR`` (2): bad usage or configuration, a ``ConfigError``
  (argparse's own usage errors exit 2 too), said on stderr as ``prog: why``;
* ``EXIT_BUS_ERROR`` (1): the bus cannot be opened or subscribed to
  (``BusError``), or a program's device/priority failure (``proc.fail``).

``Process`` is what ``run`` gets: ``open_bus`` (the bus, or the one a test
handed in: ``memq://``, LCM's in-process provider, needs no multicast) also
installs the SIGINT/SIGTERM stop flag (``proc.stopped``); ``status`` makes the
RIG_STATUS reporter (``hhr.bus.StatusReporter``: one report a second of *bus*
time, ``uptime_s`` bus time since the first report, as ``hhr::StatusReporter``);
``run`` handles messages until stopped, with drain-newest stepping
(``after_drain``, fed by ``Newest``): every message already waiting is handled,
then the work is done once on the newest input, so a process that fell behind
answers the present instead of a queue of history. A handler that raises is
reported (its traceback the first time from each place) and counted
(``errors``), and the loop goes on (``errors="count"``) or ends with exit 1
(``errors="exit"``).

Programs with their own loop (the simulator's clock, a device's socket) use
the same pieces and test ``proc.stopped`` themselves.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
import traceback
from typing import Callable, Generic, Iterable, MutableMapping, TypeVar

from hhr.bus import Bus, BusError, StatusReporter
from hhr.config import ConfigError

EXIT_OK, EXIT_BUS_ERROR, EXIT_CONFIG_ERROR = 0, 1, 2
# LCM's in-process provider: what one Bus publishes, the same Bus receives. Node
# tests run a program's ``run`` on one such bus shared with the test.
MEMQ_URL = "memq://"

T = TypeVar("T")


def parser(prog: str, description: str | None = None, *, config: bool = True, config_default: str | None = None,
           config_required: bool = False, config_help: str = "TOML config", set_example: str | None = None, bus: bool = True,
           raw_description: bool = True) -> argparse.ArgumentParser:
    """The options every main takes: ``--config FILE`` (``args.config``), ``--set KEY=VALUE``
    (repeatable, ``args.set``) and ``--lcm-url URL`` (``args.lcm_url``); ``config=False`` for a
    program without a config file, ``bus=False`` for a tool that writes a file. The program adds its
    own options to what this returns."""
    p = argparse.ArgumentParser(prog=prog, description=description,
                                formatter_class=argparse.RawDescriptionHelpFormatter if raw_description
                                else argparse.HelpFormatter)
    if config:
        p.add_argument("--config", default=config_default, required=config_required,
                       help=config_help + (" (default: %(default)s)" if config_default is not None else ""))
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a config value" + (f", e.g. --set {set_example}" if set_example else "")
                       + " (repeatable)")
    if bus:
        p.add_argument("--lcm-url", default=None, help="LCM URL (default: $LCM_DEFAULT_URL)")
    return p


def rt_priority_now() -> int:
    """This process's SCHED_FIFO priority, 0 when it runs at normal priority (RIG_STATUS rt_priority)."""
    return os.sched_getparam(0).sched_priority if os.sched_getscheduler(0) == os.SCHED_FIFO else 0


class Process:
    """One run of a main: its name, its stop flag, its bus, and the one message loop."""

    def __init__(self, prog: str, bus: Bus | None = None):
        self.prog = prog
        self._stop = False
        self._given_bus = bus
        self._seen_errors: set = set()

    @property
    def stopped(self) -> bool:
        """SIGINT/SIGTERM came, ``stop()`` was called, or the bus handed in was closed."""
        return self._stop or (self._given_bus is not None and self._given_bus.closed)

    # --- saying what is wrong ---
    def say(self, text: str) -> None:
        print(f"{self.prog}: {text}", file=sys.stderr, flush=True)

    def fail(self, text: str, code: int = EXIT_BUS_ERROR) -> int:
        """Say ``prog: text`` on stderr and return ``code`` (a device or priority failure: 1)."""
        self.say(text)
        return code

    # --- real-time priority ---
    def request_realtime(self, priority: int, why_it_matters: str = "") -> int:
        """SCHED_FIFO at ``priority`` (0: leave it) if the machine permits, as hhr-eskf and hhr-ik
        do; refused, it says so and runs on at normal priority (a driver that refused to start
        over its priority would take the robot down with it). Call before the bus exists, so
        liblcm's threads inherit it. Returns the priority the process now has (RIG_STATUS
        ``rt_priority``)."""
        if priority:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            except (PermissionError, OSError) as e:
                self.say(f"cannot run as SCHED_FIFO {priority}: {e} (needs root or CAP_SYS_NICE, or an "
                         f"rtprio limit); running at normal priority{': ' + why_it_matters if why_it_matters else ''}")
        return rt_priority_now()

    # --- the bus and the stop flag ---
    def open_bus(self, url: str | None = None, name: str | None = None) -> Bus:
        """The bus (``hhr.bus.lcm_url``), or the one handed to ``main`` (a test's ``memq://`` bus);
        installs the stop handlers. ``BusError`` if it cannot be opened (exit 1)."""
        bus = self._given_bus if self._given_bus is not None else Bus(url, name=name or self.prog)
        self.install_stop_handlers()
        return bus

    def install_stop_handlers(self) -> None:
        """SIGINT and SIGTERM set ``stopped``: every loop ends at its next turn, cleanly.
        (Only in the main thread: a test running a program in a thread on a ``memq://`` bus ends
        it with ``bus.close()``.)"""
        import threading
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, lambda *_: self.stop())

    def stop(self) -> None:
        self._stop = True

    def status(self, bus: Bus, process: str | None = None, channel: str = "RIG_STATUS") -> StatusReporter:
        """The RIG_STATUS reporter, under ``process`` (default: the program's name)."""
        return StatusReporter(bus, process or self.prog, channel=channel)

    # --- the loop ---
    def report_error(self, e: BaseException, status: StatusReporter | None = None) -> None:
        """A handler's exception: said on stderr (with its traceback the first time from each
        place), counted in ``errors`` and left as the status message."""
        self.say(f"{type(e).__name__}: {e}")
        tb = traceback.extract_tb(e.__traceback__)
        where = (tb[-1].filename, tb[-1].lineno) if tb else None
        if where not in self._seen_errors:
            self._seen_errors.add(where)
            traceback.print_exception(e, file=sys.stderr)
        if status is not None:
            status.count("errors")
            status.message = f"{type(e).__name__}: {e}"

    def step(self, bus: Bus, timeout_s: float = 0.1, after_drain: Callable[[], None] | None = None) -> bool:
        """One turn of the loop: wait up to ``timeout_s`` for a message; when one came, handle
        every message already waiting (bounded, so a flood cannot starve the work) and then call
        ``after_drain()``. True if a message came."""
        if not bus.handle(timeout_s):
            return False
        if after_drain is not None:
            for _ in range(10000):
                if not bus.handle(0):
                    break
            after_drain()
        return True

    def run(self, bus: Bus, status: StatusReporter | None = None, *, after_drain: Callable[[], None] | None = None,
            until: Callable[[], bool] | None = None, errors: str = "count", timeout_s: float = 0.1) -> int:
        """Handle messages until stopped (or ``until()`` holds); returns the exit code.
        ``errors="count"``: a handler that raises is reported and counted, the loop goes on (bad
        input never takes the process down); ``"exit"``: reported, then exit 1."""
        if errors not in ("count", "exit"):
            raise ValueError(f"errors={errors!r}: 'count' or 'exit'")
        while not self.stopped and not (until is not None and until()):
            try:
                self.step(bus, timeout_s, after_drain)
            except Exception as e:  # noqa: BLE001 - reported and counted
                self.report_error(e, status)
                if errors == "exit":
                    return EXIT_BUS_ERROR
        return EXIT_OK


class Newest(Generic[T]):
    """The newest message of type ``cls``, for drain-newest stepping: ``put`` in the handler keeps
    only the latest (counting each one it replaces as ``counters[superseded]``), ``take`` in
    ``after_drain`` returns it once."""

    def __init__(self, cls: type[T], counters: MutableMapping[str, int], superseded: str):
        self.cls = cls
        self._msg: T | None = None
        self._counters, self._name = counters, superseded

    def put(self, msg: T) -> None:
        if self._msg is not None:
            self._counters[self._name] += 1
        self._msg = msg

    def take(self) -> T | None:
        msg, self._msg = self._msg, None
        return msg


STOP_WAIT_S = 5.0   # how long a child gets to end on SIGTERM before it is killed


def stop_child(child: subprocess.Popen, wait_s: float = STOP_WAIT_S) -> int:
    """End a child process the one way every harness and device host here does: SIGTERM (a
    program's stop flag: it ends its loop and says what it has to say), up to ``wait_s`` for it to
    exit, then SIGKILL; reaped either way, a child that already ended only reaped. Returns its exit
    code (negative: the signal that ended it)."""
    return stop_children([child], wait_s)[0]


def stop_group(child: subprocess.Popen, sig: int = signal.SIGTERM, wait_s: float = STOP_WAIT_S) -> int:
    """``stop_child`` for a child that leads a process group of its own (``start_new_session=True``: a
    sheriff, a wrapper with children): ``sig`` to the whole group, up to ``wait_s`` for the child to
    exit, then SIGKILL to the group; reaped either way. Its exit code."""
    if child.poll() is None:
        try:
            os.killpg(child.pid, sig)
        except ProcessLookupError:
            pass
        try:
            return child.wait(wait_s)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(child.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    return child.wait()


def stop_children(children: Iterable[subprocess.Popen], wait_s: float = STOP_WAIT_S) -> list[int]:
    """``stop_child`` for several at once: SIGTERM to every one first (they end side by side, as a
    rig's processes do), then up to ``wait_s`` in all for them to exit, SIGKILL to any still
    running. Their exit codes, in order."""
    children = list(children)
    for child in children:
        if child.poll() is None:
            child.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + wait_s
    codes = []
    for child in children:
        try:
            codes.append(child.wait(max(0.0, deadline - time.monotonic())))
        except subprocess.TimeoutExpired:
            child.kill()
            codes.append(child.wait())
    return codes


def main(prog: str, ap: argparse.ArgumentParser, run: Callable[[Process, argparse.Namespace], int],
         argv: list[str] | None = None, bus: Bus | None = None) -> int:
    """Parse ``argv`` with ``ap`` and return ``run(Process(prog, bus), args)``; a ``ConfigError``
    from it exits 2 and a ``BusError`` exits 1, each said on stderr as ``prog: why``."""
    args = ap.parse_args(argv)
    proc = Process(prog, bus)
    try:
        return run(proc, args)
    except ConfigError as e:
        return proc.fail(str(e), EXIT_CONFIG_ERROR)
    except BusError as e:
        return proc.fail(str(e), EXIT_BUS_ERROR)


__all__ = ["EXIT_OK", "EXIT_BUS_ERROR", "EXIT_CONFIG_ERROR", "MEMQ_URL", "parser", "Process", "Newest", "main", "stop_child", "stop_children", "stop_group",
           "Bus", "BusError", "StatusReporter", "ConfigError"]
