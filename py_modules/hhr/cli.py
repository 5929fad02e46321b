"""The ``hhr`` command: one entry point, one subcommand module each.

Every module in ``hhr.commands`` defines ``register(subparsers)``, adding its
subcommand(s) with ``set_defaults(func=...)``; ``func(args)`` returns the exit
code. So a module adds a subcommand without editing this file.

It runs on the skeleton every main shares (``hhr.process.main``): a ``ConfigError`` that a
subcommand lets through (a bad ``--set``, a config it cannot use) exits 2 and a ``BusError``
exits 1, each said as ``hhr: why``, as every program's; ``--help`` and usage errors are
argparse's (exit 0 and 2); Ctrl-C exits 130. Its options are not ``process.parser``'s: the
``hhr`` command has no config, ``--set`` or bus of its own; each subcommand adds those it takes.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import hhr.commands
from hhr import process


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hhr", description="hhr: shared control for hand-held robots. "
        "Run `hhr COMMAND --help` for each command.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(hhr.commands.__path__), key=lambda i: i.name):
        mod = importlib.import_module(f"hhr.commands.{info.name}")
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()

    def run(proc: process.Process, args: argparse.Namespace) -> int:
        if not getattr(args, "func", None):
            parser.print_help()
            return process.EXIT_CONFIG_ERROR      # no subcommand: a usage error
        return int(args.func(args) or 0)
    try:
        return process.main("hhr", parser, run, argv)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
