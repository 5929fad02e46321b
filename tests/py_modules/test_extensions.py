"""hhr.extensions: $HHR_PYTHON_EXT comes before the tree's build/python, as documented
(bench/spray_bench.py and A/B timing of two builds rely on it)."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_hhr_python_ext_is_searched_before_build_python(tmp_path):
    # a stand-in for the octree extension, under the same name as the one in build/python
    (tmp_path / "hhr_octree_ext.py").write_text("WHERE = 'override'\n")
    code = ("from hhr import extensions; m = extensions.load('hhr_octree_ext', 'the octree'); "
            "print(getattr(m, 'WHERE', m.__file__))")
    env = dict(os.environ, HHR_PYTHON_EXT=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "override", out.stdout + out.stderr
