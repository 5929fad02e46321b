"""Writes its argv and a few environment variables as JSON to $PROBE_DIR/$PROBE.json."""
import json
import os
import sys
from pathlib import Path

out = Path(os.environ["PROBE_DIR"]) / f"{os.environ['PROBE']}.json"
env = {k: os.environ.get(k) for k in ("B", "C", "HHR_RIG", "HHR_PROCESS")}
tmp = out.with_suffix(".tmp")
tmp.write_text(json.dumps({"argv": sys.argv[1:], "env": env}))
tmp.rename(out)
