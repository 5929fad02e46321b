"""Rigs: procman configs and the lone-ranger runner (``hhr rig run``)."""
from hhr.rig.procman_config import Command, Config, ProcmanConfigError, dump, load, parse, with_args
from hhr.rig.runner import Runner, expand_exec, new_run_dir
from hhr.rig.check import check_config

__all__ = ["Command", "Config", "ProcmanConfigError", "Runner", "check_config", "dump", "expand_exec", "load", "new_run_dir",
           "parse", "with_args"]
