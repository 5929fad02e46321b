"""Subcommands of ``hhr``: each module defines ``register(subparsers)`` (see hhr/cli.py)."""
