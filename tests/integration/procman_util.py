"""The real procman for tests: ``hhr.rig.procman``'s, and a test without it skips with the reason."""
from __future__ import annotations

from pathlib import Path

import pytest

from hhr.rig import procman


def procman_bin() -> Path:
    """build/procman/bin (built from $PROCMAN_SRC when missing); skips when it cannot be had."""
    try:
        return procman.procman_bin()
    except procman.ProcmanMissing as e:
        pytest.skip(str(e))
