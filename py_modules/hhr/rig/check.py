"""Checking a procman config before it runs: programs not on PATH, empty execs, and what
would behave differently under procman's own deputy (``hhr rig check``, ``hhr study``)."""
from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

from hhr.rig.runner import Runner, dropped_final_word, expand_exec, separate_args

# What `hhr rig run` and `hhr rig deputy` give every command; any other variable is
# unset under a deputy started with nothing set, and procman passes it on literally.
PROVIDED_VARS = {"HHR_RUN_DIR"}


def check_config(config, procman: bool = True) -> list[str]:
    """Problems that would make commands fail at start (programs not on PATH, empty
    execs) and, with ``procman``, what would behave differently under procman's
    deputy (see ``hhr rig check --help``)."""
    r = Runner(config, run_dir=Path("/nonexistent"), bus=None)
    rig = Path(config.path).stem
    problems = list(config.warnings) if procman else []
    var = re.compile(r"\$\{?([A-Za-z_][A-Za-z_0-9]*)")
    for c in config.commands:
        where = f"{config.path}:{c.line}: command {c.id!r}"
        args, env = expand_exec(c.exec, r.env)
        words = separate_args(c.exec)
        prefix = dict(w.split("=", 1) for w in words[:len(words) - len(args)])
        if not args:
            problems.append(f"{where}: empty exec")
        elif not shutil.which(args[0], path=env.get("PATH", os.defpath)):
            problems.append(f"{where}: {args[0]!r} not found on PATH")
        if not procman:
            continue
        if (w := dropped_final_word(c.exec)) is not None:
            problems.append(f"{where}: procman's deputy drops the final one-character word {w!r} "
                            f"(its bug): quote it or end with a longer word")
        for name in sorted({m.group(1) for w in words[len(prefix):] for m in var.finditer(w)} - PROVIDED_VARS):
            problems.append(f"{where}: uses ${{{name}}}: a deputy without it passes the text ${{{name}}} "
                            "literally; pass options with --args or a config file instead (docs/rigs.md)")
        if args and args[0].startswith("hhr"):
            if prefix.get("HHR_PROCESS") != c.id:
                problems.append(f"{where}: does not start with HHR_PROCESS={c.id} (under procman it would "
                                f"report as {prefix.get('HHR_PROCESS') or 'its program name'})")
            if prefix.get("HHR_RIG") != rig:
                problems.append(f"{where}: does not start with HHR_RIG={rig} (under procman it would "
                                f"report rig {prefix.get('HHR_RIG', '')!r})")
    return problems
