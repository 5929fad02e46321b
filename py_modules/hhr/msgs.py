"""All hhr message types, and decoding of raw LCM payloads by fingerprint.

Types come from the bindings lcm-gen writes at build time (see hhr/__init__.py).
"""
from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any, Mapping, TypeVar

def _discover() -> tuple[str, ...]:
    """Every generated type module (``*_t.py``) on the package path."""
    import hhr
    names: set[str] = set()
    for d in hhr.__path__:
        names.update(p.stem for p in Path(d).glob("*_t.py"))
    if not names:
        raise ImportError("hhr message bindings not found: run `make build` first "
                          "(they are generated into build/lcmtypes)")
    return tuple(sorted(names))


TYPE_NAMES = _discover()


def _load():
    types = {}
    for name in TYPE_NAMES:
        try:
            mod = importlib.import_module(f"hhr.{name}")
        except ModuleNotFoundError as e:
            raise ImportError(
                f"hhr message type {name} not found: run `make build` first "
                f"(bindings are generated into build/lcmtypes)") from e
        types[name] = getattr(mod, name)
    return types


TYPES = _load()
globals().update(TYPES)
BY_FINGERPRINT = {cls._get_packed_fingerprint(): cls for cls in TYPES.values()}

# Deprecated type -> its successor: the same fields with ``int32_t seq`` after ``utime`` (issue 18,
# lcmtypes/README.md "Deprecated types"). Old logs carry the old types; live processes publish and
# subscribe to the successors only. The one place that knows which old name stands for which new
# type: a reader of old logs takes a message of a key's type as one of its value's.
# (paint_state_t is deprecated too, but replaced by paint_update_t, a different message: not here.)
SUCCESSOR: dict[str, Any] = {old: TYPES[old.removesuffix("_t") + "2_t"] for old in (
    "state_t", "ee_target_t", "joint_cmd_t", "joint_state_t", "gantry_cmd_t", "valve_schedule_t",
    "valve_state_t", "trigger_t", "line_progress_t", "alignment_t", "trial_event_t")}

_V = TypeVar("_V")


def current_type(cls: Any) -> Any:
    """The type a message of ``cls`` stands for today: its successor if ``cls`` is deprecated, else
    ``cls`` (an old log's ``state_t`` reads as a ``state2_t``)."""
    return SUCCESSOR.get(cls.__name__, cls)


def with_deprecated(table: Mapping[str, _V], prefix: str = "") -> dict[str, _V]:
    """``table``, keyed by type name (``prefix`` + name, e.g. "hhr.state2_t"), with an entry for each
    deprecated type whose successor has one: the successor's (a converter of old logs)."""
    out = dict(table)
    for old, new in SUCCESSOR.items():
        if prefix + new.__name__ in table:
            out.setdefault(prefix + old, table[prefix + new.__name__])
    return out


class DecodeError(ValueError):
    """A payload that is not a valid hhr message."""


def decode(data: bytes):
    """Decode any hhr message from its LCM payload; raises DecodeError naming the problem."""
    if len(data) < 8:
        raise DecodeError(f"payload of {len(data)} bytes is shorter than a fingerprint")
    cls = BY_FINGERPRINT.get(data[:8])
    if cls is None:
        raise DecodeError(f"unknown fingerprint {data[:8].hex()}")
    try:
        return cls.decode(data)
    except Exception as e:  # lcm-gen raises ValueError / struct.error on truncation
        raise DecodeError(f"malformed {cls.__name__}: {e}") from e


def type_of(data: bytes):
    """The message class a payload carries, or None."""
    return BY_FINGERPRINT.get(data[:8]) if len(data) >= 8 else None


def __getattr__(name: str) -> Any:
    """Only for a name that is no generated type (those are set above, from the build). Declared so
    that the type checker, which cannot see the build's bindings, takes ``msgs.imu_t`` as a type."""
    raise AttributeError(f"module 'hhr.msgs' has no attribute {name!r} (not an hhr message type; "
                         f"the types: {', '.join(TYPES)})")


__all__ = ["TYPES", "BY_FINGERPRINT", "SUCCESSOR", "DecodeError", "current_type", "decode", "type_of",
           "with_deprecated", *TYPES]
