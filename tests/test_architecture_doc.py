"""docs/architecture.md is the contract: every type it names is an lcmtypes/ file, every
lcmtypes/ file is named there, and every channel it lists is one the code uses."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOC = (REPO / "docs" / "architecture.md").read_text()


def contract_tables() -> list[list[str]]:
    """The rows of the tables before the first level-one heading after the title."""
    top = DOC.split("\n# ", 1)[0]
    return [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in top.splitlines() if line.startswith("|") and not line.startswith("|---")]


def test_every_type_named_exists_and_every_type_is_named():
    types = {p.stem for p in (REPO / "lcmtypes").glob("*.lcm")}
    named = set(re.findall(r"\b([a-z][a-z0-9_]*_t)\b", DOC.split("\n# ", 1)[0]))
    hhr_named = {t for t in named if t in types or re.search(rf"`hhr\.{t}`", DOC)}
    assert not (hhr_named - types), f"named in docs/architecture.md but no lcmtypes/*.lcm: {hhr_named - types}"
    assert not (types - named), f"lcmtypes without a word in docs/architecture.md: {sorted(types - named)}"


def test_every_channel_listed_is_used_by_the_code():
    channels = set()
    for row in contract_tables():
        channels.update(re.findall(r"`([A-Z][A-Z0-9_]+)`", row[0]))
    assert {"IMU", "STATE_ROBOT", "JOINT_CMD", "TRUTH_ROBOT", "PAINT_STATE"} <= channels
    sources = subprocess.run(["git", "ls-files", "py_modules", "c_modules", "config", "procman", "firmware"],
                             cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    text = "\n".join((REPO / f).read_text(errors="replace") for f in sources
                     if f.endswith((".py", ".cpp", ".hpp", ".toml", ".procman", ".c", ".h")) and (REPO / f).is_file())
    unused = sorted(c for c in channels if f'"{c}"' not in text and f"'{c}'" not in text)
    assert not unused, f"channels in docs/architecture.md that no code names: {unused}"
