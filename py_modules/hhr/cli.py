"""The ``hhr`` command: one entry point, one subcommand module each.

Every module in ``hhr.commands`` defines ``register(subparsers)``, adding its
subcommand(s) with ``set_defaults(func=...)``; ``func(args)`` returns the exit
code. So a module adds a subcommand without editing this file.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import hhr.commands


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
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
