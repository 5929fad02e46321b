"""Every program the project ships answers --help, and refuses an unknown option."""
from __future__ import annotations

import os
import subprocess
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def console_scripts() -> list[str]:
    meta = tomllib.loads((REPO / "py_modules" / "pyproject.toml").read_text())
    return sorted(meta["project"]["scripts"])


def built_programs() -> list[str]:
    bindir = REPO / "build" / "bin"
    return sorted(p.name for p in bindir.iterdir()
                  if p.is_file() and os.access(p, os.X_OK) and p.name.startswith("hhr"))


def resolve(name: str) -> str:
    for d in (REPO / "build" / "bin", REPO / ".venv" / "bin"):
        if (d / name).exists():
            return str(d / name)
    raise AssertionError(f"{name} not installed: run make build")


@pytest.mark.parametrize("name", console_scripts() + built_programs())
def test_help(name):
    p = subprocess.run([resolve(name), "--help"], capture_output=True, text=True, timeout=30)
    assert p.returncode == 0, p.stderr
    assert "usage" in (p.stdout + p.stderr).lower()


@pytest.mark.parametrize("name", console_scripts() + built_programs())
def test_unknown_option_is_refused(name):
    p = subprocess.run([resolve(name), "--no-such-option-hhr"], capture_output=True, text=True, timeout=30,
                       stdin=subprocess.DEVNULL)
    assert p.returncode != 0
    assert p.stderr.strip(), "refused without saying why"


def hhr_subcommands() -> list[str]:
    from hhr.cli import build_parser
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sorted(sub.choices)


@pytest.mark.parametrize("sub", hhr_subcommands())
def test_every_hhr_subcommand_has_help(sub):
    """`hhr SUB --help` runs, exits 0 and prints that subcommand's own usage."""
    p = subprocess.run([resolve("hhr"), sub, "--help"], capture_output=True, text=True, timeout=30,
                       stdin=subprocess.DEVNULL)
    assert p.returncode == 0, p.stderr
    assert f"usage: hhr {sub}" in p.stdout, p.stdout[:300]


def test_the_hhr_parser_can_be_built_again_and_again():
    # the calibrate group was kept in a table keyed by id(subparsers): a parser built after an
    # earlier one was garbage-collected could get its id and then its group ("conflicting
    # subparser: single-axis"), which broke the docs test's collection; the old table failed
    # here within ~30 parsers
    import argparse
    import gc

    from hhr.commands import calibrate
    for _ in range(200):
        p = argparse.ArgumentParser()
        sub = p.add_subparsers(dest="command")
        calibrate.register(sub)
        assert p.parse_args(["calibrate", "single-axis", "m.toml"]).calibration == "single-axis"
        del p, sub
        gc.collect(0)
