"""procman's wire (``procman_lcm`` types, generated at build time from
lcmtypes/procman_lcm/ into build/lcmtypes): what ``hhr rig status`` reads from
the real deputies (PM_INFO), ``hhr log output`` from a log (PM_OUTPUT) and a
simulator's readiness wait from the sheriff (PM_ORDERS: which commands it runs).
A leaf, as ``hhr.msgs``: the layers above (sim, rig, commands) import it."""
from __future__ import annotations

import os
import sys
from pathlib import Path

_gen = Path(os.environ.get("HHR_LCMTYPES_DIR") or Path(__file__).resolve().parents[2] / "build" / "lcmtypes" / "hhr").parent
if (_gen / "procman_lcm").is_dir() and str(_gen) not in sys.path:
    sys.path.append(str(_gen))

try:
    from procman_lcm import deputy_info_t, orders_t, output_t  # noqa: E402
except ImportError as e:  # pragma: no cover - a tree without make build
    raise ImportError("procman_lcm bindings not found: run `make build` (generated into build/lcmtypes)") from e

INFO, ORDERS, OUTPUT, DISCOVER = "PM_INFO", "PM_ORDERS", "PM_OUTPUT", "PM_DISCOVER"

__all__ = ["DISCOVER", "INFO", "ORDERS", "OUTPUT", "deputy_info_t", "orders_t", "output_t", "command_output"]


def command_output(log_path, command: str | None = None, deputy: str | None = None):
    """Yield (utime, deputy_id, command_id, text) of every PM_OUTPUT chunk in a log,
    optionally of one command and/or deputy (command "" = the deputy itself)."""
    from hhr.lcmlog import LogReader
    with LogReader(log_path, channels={OUTPUT}) as log:
        for _ts, _ch, data in log.iter_raw():
            try:
                m = output_t.decode(data)
            except ValueError:
                continue   # not procman's output_t: counted by hhr log info (bad:PM_OUTPUT), not text
            if deputy is not None and m.deputy_id != deputy:
                continue
            for cid, text in zip(m.command_ids, m.text):
                if command is None or cid == command:
                    yield m.utime, m.deputy_id, cid, text
