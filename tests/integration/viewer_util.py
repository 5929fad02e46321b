"""Start hhr-viewer as a real process on a private bus for the viewer's tests and bench."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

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
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env=env or os.environ.copy())
        self.lines: list[str] = []
        self.url = self.control_url = self.token = None
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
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
            out, err = self.proc.communicate()
            raise AssertionError(f"hhr-viewer did not start:\n{''.join(self.lines)}{out}\n{err}")
        # keep draining stdout so the process never blocks on a full pipe
        threading.Thread(target=self.proc.stdout.read, daemon=True).start()

    def close(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        err = self.proc.stderr.read()
        return self.proc.returncode, err
