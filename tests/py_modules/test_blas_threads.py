"""Every hhr process runs numpy's BLAS on one thread unless the user sets OPENBLAS_NUM_THREADS: a
second BLAS thread spin-waits, and two SCHED_FIFO spray planners on a 2-core machine spent seconds
inside one small matrix product each (the package `hhr` sets the default before numpy loads)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

COUNT = ("import os, numpy as np; a = np.random.rand(300, 300); a @ a; "
         "print(len(os.listdir('/proc/self/task')), os.environ.get('OPENBLAS_NUM_THREADS'))")


def threads(first_import: str, **env) -> tuple[int, str]:
    e = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    e.update(env)
    out = subprocess.run([sys.executable, "-c", first_import + COUNT], env=e, capture_output=True,
                         text=True, check=True, timeout=120).stdout.split()
    return int(out[0]), out[1]


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="OpenBLAS starts one thread per CPU: needs 2 CPUs to tell")
def test_a_process_that_imports_hhr_first_runs_blas_on_one_thread():
    alone, _ = threads("")
    assert alone > 1, "numpy alone uses one BLAS thread here: this test could not tell"
    # an entry point (console script) imports its hhr module first, as this does
    assert threads("import hhr.spray.planner_process; ") == (1, "1")


def test_the_user_still_chooses():
    n, v = threads("import hhr; ", OPENBLAS_NUM_THREADS="2")
    assert v == "2"
    if (os.cpu_count() or 1) >= 2:
        assert n == 2
