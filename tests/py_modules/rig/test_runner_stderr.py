"""A command that fails: the runner's report carries the end of its stderr (the cause), not only the file name."""
from __future__ import annotations

from hhr.rig import Runner, parse
from hhr.rig.runner import stderr_tail


def test_failure_report_shows_the_stderr_tail(tmp_path):
    text = 'cmd "player" { exec = "sh -c \'echo noise >&2; echo \\"cannot open log: No such file\\" >&2; exit 1\'"; deputy = "localhost"; }'
    cfg = parse(text, str(tmp_path / "t.procman"))
    lines: list[str] = []
    Runner(cfg, tmp_path, echo=lines.append).run(until_exit="player", tick_s=0.02)
    report = next(ln for ln in lines if "exited with code 1" in ln)
    assert "player.stderr" in report
    assert "| cannot open log: No such file" in report and "| noise" in report


def test_tail_is_the_last_lines_only(tmp_path):
    p = tmp_path / "x.stderr"
    p.write_text("".join(f"line {i}\n" for i in range(100)))
    tail = stderr_tail(p, lines=3)
    assert tail.splitlines()[1:] == ["    | line 97", "    | line 98", "    | line 99"]
    assert stderr_tail(tmp_path / "missing") == ""
