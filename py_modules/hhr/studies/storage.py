"""Where a study's data lives, written so a crash loses nothing.

``<root>/<study>/p<NN>/``: ``participant.json`` (order, model), ``session.json``
(each trial's status), ``t<KK>/`` per trial (the rig's run folder: bus.lcmlog,
each process's output, the trial's sim config, ``answers.json``), and
``survey.json`` at the end. Every JSON file is written to a temporary file,
fsync'ed and renamed over the old one (atomic on POSIX), so a reader sees
either the old or the new version, never half of one.

The root is ``$HHR_STUDY_ROOT`` or ``logs/studies`` (ignored by git).
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


def study_root(root: str | Path | None = None) -> Path:
    if root:
        return Path(root)
    env = os.environ.get("HHR_STUDY_ROOT")
    if env:
        return Path(env)
    from hhr import REPO_ROOT
    return REPO_ROOT / "logs" / "studies"


def write_json(path: str | Path, data) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1, sort_keys=True)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    dfd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)


def read_json(path: str | Path, default=None):
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        return default


def participant_dir(root: Path, study: str, participant: int) -> Path:
    return Path(root) / study / f"p{participant:02d}"


def trial_dir(pdir: Path, trial: int) -> Path:
    return Path(pdir) / f"t{trial:02d}"


def participants(root: Path, study: str) -> list[tuple[int, Path]]:
    base = Path(root) / study
    out = []
    if base.is_dir():
        for d in sorted(base.iterdir()):
            if d.is_dir() and d.name.startswith("p") and d.name[1:].isdigit() and (d / "session.json").exists():
                out.append((int(d.name[1:]), d))
    return out


def write_toml(path: str | Path, data: dict) -> None:
    """A small TOML writer for the trial's sim config: nested tables of numbers,
    strings, booleans and (nested) lists of them."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v) if not isinstance(v, float) else repr(float(v))
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        raise TypeError(f"cannot write {type(v).__name__} to TOML")

    lines: list[str] = []

    def table(d: dict, name: str):
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict)}
        subs = {k: v for k, v in d.items() if isinstance(v, dict)}
        if name and scalars:
            lines.append(f"[{name}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {val(v)}")
        for k, v in subs.items():
            table(v, f"{name}.{k}" if name else k)

    table(data, "")
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)


def merge_flat(base: dict, flat: dict) -> dict:
    """Apply dotted-key overrides to a nested dict (a copy)."""
    import copy
    out = copy.deepcopy(base)
    for key, v in flat.items():
        d = out
        parts = key.split(".")
        for k in parts[:-1]:
            d = d.setdefault(k, {})
            if not isinstance(d, dict):
                raise ValueError(f"override {key}: {k} is not a table")
        d[parts[-1]] = v
    return out
