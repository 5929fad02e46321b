"""The clip tool (python -m hhr.bridges.sims.aruco_clip) on the process skeleton: --help, bad options
and an unusable output folder exit 2 naming what is wrong; a run writes the clip, and its seeded
poses are those of the stored clip in data/aruco_clip."""
from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

STORED = Path(__file__).resolve().parents[4] / "data" / "aruco_clip"
PROG = "python -m hhr.bridges.sims.aruco_clip"


def clip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hhr.bridges.sims.aruco_clip", *args], capture_output=True,
                          text=True, timeout=300, stdin=subprocess.DEVNULL)


def test_help():
    p = clip("--help")
    assert p.returncode == 0, p.stderr
    assert f"usage: {PROG}" in p.stdout and "--quality" in p.stdout


@pytest.mark.parametrize("args, says", [(["--frames", "0"], "--frames must be >= 1"),
                                        (["--quality", "101"], "--quality must be within 0-100"),
                                        (["--no-such-option-hhr"], "unrecognized arguments")])
def test_bad_options_exit_2_naming_the_option(tmp_path, args, says):
    p = clip(str(tmp_path / "out"), *args)
    assert p.returncode == 2 and says in p.stderr, p.stderr
    assert not (tmp_path / "out").exists()


def test_an_output_folder_that_cannot_be_made_exits_2_naming_it(tmp_path):
    (tmp_path / "a_file").write_text("")
    p = clip(str(tmp_path / "a_file" / "out"), "--frames", "1")
    assert p.returncode == 2, p.stderr
    assert p.stderr.startswith(f"{PROG}: {tmp_path / 'a_file' / 'out'}: "), p.stderr
    assert "Traceback" not in p.stderr


def test_a_run_writes_the_clip_with_the_stored_clips_poses(tmp_path):
    p = clip(str(tmp_path), "--frames", "8")
    assert p.returncode == 0, p.stderr
    said = json.loads(p.stdout)
    assert said["frames"] == 8 and said["bytes"] == (tmp_path / "clip.avi").stat().st_size > 0
    rows = list(csv.DictReader(open(tmp_path / "poses.csv")))
    stored = list(csv.DictReader(open(STORED / "poses.csv")))
    assert len(rows) == 8
    # the poses are seeded and depend on the clip's length only in its last 6 frames (leaving the board)
    assert rows[:2] == stored[:2]
    assert json.loads((tmp_path / "camera.json").read_text()) == json.loads((STORED / "camera.json").read_text())
