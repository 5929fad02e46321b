"""The type checker `make test` runs (tools/run-tests.sh, py_modules/pyproject.toml [tool.mypy])
sees the bus's types: a subscription whose handler takes another type than the one subscribed
is refused, the right one passes."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

SNIPPET = '''
from hhr.bus import Bus


class pose_t:
    utime: int = 0

    @classmethod
    def decode(cls, data: bytes) -> "pose_t":
        return cls()


def on_pose(m: pose_t) -> None: ...
def on_count(n: int) -> None: ...


bus = Bus("memq://")
bus.subscribe("POSE", pose_t, on_pose)
bus.subscribe("POSE", pose_t, on_count)
'''


def mypy(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mypy", *args], cwd=REPO / "py_modules",
                          capture_output=True, text=True, timeout=600)


def test_a_handler_of_the_wrong_type_is_refused(tmp_path):
    f = tmp_path / "snippet.py"
    f.write_text(SNIPPET)
    out = mypy(str(f))
    assert out.returncode == 1, out.stdout + out.stderr
    errors = [ln for ln in out.stdout.splitlines() if ": error:" in ln]
    assert len(errors) == 1 and "snippet.py:19:" in errors[0] and "Callable[[int], None]" in errors[0], out.stdout
