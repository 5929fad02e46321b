"""`hhr rig run|config|sheriff CONFIG --args ...` refuse an unusable config or --args the same way:
one line `<prog>: why` on stderr and exit 2 (hhr.commands.rig.load_with_args), before starting anything."""
from __future__ import annotations

import pytest

from hhr import cli

RIG = "procman/drawing-sim.procman"
CASES = [
    (["--args", "nope=x"], "no command 'nope' to add arguments to (have: eskf,"),   # KeyError: its text, no quotes
    (["--args", "planner"], "--args 'planner': expected CMD=TEXT"),                # ValueError
]


@pytest.mark.parametrize("sub,prog", [("run", "hhr rig"), ("config", "hhr rig config"),
                                      ("sheriff", "hhr rig sheriff")])
@pytest.mark.parametrize("extra,why", CASES)
def test_bad_args_exit_2_with_the_programs_prefix(sub, prog, extra, why, repo, monkeypatch, capsys):
    monkeypatch.chdir(repo)
    assert cli.main(["rig", sub, RIG, *extra]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"{prog}: ") and why in err[0], err


@pytest.mark.parametrize("sub,prog", [("run", "hhr rig"), ("config", "hhr rig config"),
                                      ("sheriff", "hhr rig sheriff")])
def test_an_unreadable_config_exits_2(sub, prog, tmp_path, capsys):
    missing = tmp_path / "nothere.procman"
    assert cli.main(["rig", sub, str(missing)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{prog}: {missing}") and "cannot read" in err, err
