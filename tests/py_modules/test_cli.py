"""The `hhr` command on the process skeleton (hhr.cli -> hhr.process.main): a config error a
subcommand lets through is one line `hhr: why` and exit 2, as for every program (it was a
traceback and exit 1); no subcommand is a usage error (2)."""
from __future__ import annotations

from hhr import cli


def test_a_config_error_is_said_and_exits_2(capsys):
    assert cli.main(["drawing", "info", "--set", "planner.nope=1"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("hhr: ") and "unknown key(s) nope" in err[0], err


def test_no_subcommand_is_a_usage_error(capsys):
    assert cli.main([]) == 2
    assert "COMMAND" in capsys.readouterr().out
