"""A bench says how long before it starts (from its steps) and the time left after each step."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from hhr import benchtime


def test_estimate_is_the_sum_of_the_steps_and_the_time_left_follows_what_was_measured():
    lines: list[str] = []
    now = [1000.0]
    p = benchtime.Plan("x", [("a", 10.0), ("b", 20.0), ("c", 30.0)], "basis words", echo=lines.append, t0=now[0])
    p.elapsed_s = lambda: now[0] - p.t0
    assert p.remaining_s() == 60.0
    p.start()
    assert "3 steps" in lines[0] and "estimate 60 s" in lines[0] and "basis words" in lines[0]
    now[0] += 20.0            # step a took twice its estimate: the rest will too
    p.done()
    assert p.remaining_s() == pytest.approx(100.0)
    assert "1/3 steps (a) done" in lines[1] and f"about {benchtime.fmt_duration(100)} left" in lines[1]
    p.done()
    p.done()
    assert "all 3 steps done" in lines[-1]
    p.done()                  # one too many: nothing
    assert len(lines) == 4


def test_a_plan_refuses_nonsense():
    with pytest.raises(ValueError):
        benchtime.Plan("x", [], "b")
    with pytest.raises(ValueError):
        benchtime.Plan("x", [("a", float("nan"))], "b")


def test_cpu_slowdown_is_at_least_one():
    f, why = benchtime.cpu_slowdown()
    assert f >= 1.0 and why


def test_shell_interface_keeps_the_plan_between_calls(tmp_path):
    state = tmp_path / "plan.json"
    run = lambda *a: subprocess.run([sys.executable, "-m", "hhr.benchtime", *a], capture_output=True, text=True)
    r = run("start", str(state), "sh", "two runs", "--quick", "make bench-sh QUICK=1", "one=5", "two=7.5")
    assert r.returncode == 0, r.stderr
    assert "2 steps, estimate 12 s (two runs)" in r.stderr and "a quick variant: make bench-sh QUICK=1" in r.stderr
    assert json.loads(state.read_text())["steps"] == [["one", 5.0], ["two", 7.5]]
    r = run("done", str(state))
    assert r.returncode == 0 and "1/2 steps (one) done" in r.stderr
    r = run("start", str(state), "sh", "b", "oops")
    assert r.returncode == 2 and "LABEL=SECONDS" in r.stderr
