"""hhr-viewer started as a real process on a bus of its own, and the headless chromium that opens
it: what the viewer's integration tests and bench/viewer_bench.py both run.

    v = Viewer(lcm_url, scene, tmp)              # v.url: the read-only page, v.control_url: with the token
    browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
    ...
    code, stderr = v.close()
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO

from hhr.process import stop_child

CHROMIUM = "/usr/bin/chromium"
# Debian's chromium, never a browser playwright downloads. --disable-gpu leaves
# WebGL on SwiftShader (software), which is what CI machines have.
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


class Viewer:
    """An hhr-viewer process; ``url`` is the read-only page, ``control_url`` has the token."""

    def __init__(self, lcm_url: str, scene: dict | None, tmp: Path, *extra: str, env=None):
        args = [sys.executable, "-m", "hhr.viewer.process", "--port", "0", "--lcm-url", lcm_url, *extra]
        if scene is not None:
            p = tmp / "scene.json"
            p.write_text(json.dumps(scene))
            args += ["--scene", str(p)]
        self.proc: subprocess.Popen[str] = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                            text=True, env=env or os.environ.copy())
        out, err = self.proc.stdout, self.proc.stderr
        assert out is not None and err is not None   # both piped
        self._err: IO[str] = err
        self.lines: list[str] = []
        self.url = self.control_url = self.token = None
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            line = out.readline()
            if not line:
                break
            self.lines.append(line)
            m = re.search(r"control URL (\S+)\?token=(\S+)", line)
            if m:
                self.url, self.token = m.group(1), m.group(2)
                self.control_url = f"{self.url}?token={self.token}"
                break
        if self.url is None:
            self.proc.kill()
            rest, said = self.proc.communicate()
            raise AssertionError(f"hhr-viewer did not start:\n{''.join(self.lines)}{rest}\n{said}")
        # keep draining stdout so the process never blocks on a full pipe
        threading.Thread(target=out.read, daemon=True).start()

    def close(self) -> tuple[int, str]:
        """Stop it (``hhr.process.stop_child``); its exit code and everything it said on stderr."""
        code = stop_child(self.proc, 10)
        return code, self._err.read()
