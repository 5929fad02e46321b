"""Typed configuration: TOML files loaded into dataclasses, with CLI overrides.

Every process reads its parameters from a TOML file under ``config/`` and
accepts ``--set section.key=value`` overrides. Unknown keys, missing required
keys and values of the wrong type are errors that name the file and the key.
"""
from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from pathlib import Path


class ConfigError(ValueError):
    """A config that cannot be used; the message names the file and the key."""


def _coerce(value, tp, where: str):
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {type(value).__name__}")
        return from_dict(tp, value, where)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(value, args[0], where)
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        (arg, *rest) = typing.get_args(tp) or (typing.Any,)
        if origin is tuple and rest and rest[0] is not Ellipsis:
            if len(value) != len(typing.get_args(tp)):
                raise ConfigError(f"{where}: expected {len(typing.get_args(tp))} values, got {len(value)}")
            return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, typing.get_args(tp))))
        out = [_coerce(v, arg, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        v = float(value)
        if v != v or v in (float("inf"), float("-inf")):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return v
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def from_dict(cls, data: dict, where: str = "config"):
    """Build dataclass ``cls`` from ``data``; every field checked, unknown keys rejected."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(data) - set(fields)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(sorted(unknown))} "
                          f"(known: {', '.join(fields)})")
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _coerce(data[name], hints[name], f"{where}.{name}")
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{where}: missing required key {name!r}")
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if check is not None:
        try:
            check()
        except ConfigError:
            raise
        except ValueError as e:
            raise ConfigError(f"{where}: {e}") from e
    return obj


def parse_override(text: str) -> tuple[list[str], object]:
    """``a.b=1.5`` -> (["a", "b"], 1.5); the value is parsed as TOML, else kept as a string."""
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected key=value")
    key, raw = text.split("=", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.strip().split("."), value


OVERLAY_ENV = "HHR_CONFIG_OVERLAY"


def _merge(base: dict, over: dict) -> dict:
    """``over`` on top of ``base``: tables merge key by key, anything else (arrays too) replaces."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def overlay_path(path: str | Path) -> Path | None:
    """The overlay for config ``path``: ``$HHR_CONFIG_OVERLAY/<its path in the repository>``
    (e.g. ``DIR/config/robots/natnet.toml``; a file outside it: ``DIR/<its name>``) when that exists.

    A rig runs unchanged on hardware and against simulated devices: only where the
    devices are (ports, addresses) differs, and that comes from an overlay folder
    named by the environment (``hhr-sim-hw --write-overlay DIR``), never from the
    rig's command lines."""
    import os
    d = os.environ.get(OVERLAY_ENV)
    if not d:
        return None
    from hhr import REPO_ROOT
    path = Path(path)
    try:
        rel = path.resolve().relative_to(REPO_ROOT.resolve())
    except ValueError:
        rel = Path(path.name)
    p = Path(d) / rel
    return p if p.is_file() else None


def read_toml(path: str | Path, what: str = "config file") -> dict:
    """The TOML table in ``path``; a ConfigError naming the file when it is missing (``no such
    <what>``) or not TOML."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such {what}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: {e}") from None


def load_data(path: str | Path | None, overrides: typing.Sequence[str] = ()) -> tuple[dict, str]:
    """The raw TOML table of ``path`` (empty when None) with its overlay (see
    ``overlay_path``) and ``--set`` overrides applied, and the name to report
    errors under."""
    data: dict = {}
    where = "defaults"
    if path is not None:
        p = Path(path)
        where = str(p)
        data = read_toml(p)
        ov = overlay_path(p)
        if ov is not None:
            try:
                data = _merge(data, tomllib.loads(ov.read_text()))
            except tomllib.TOMLDecodeError as e:
                raise ConfigError(f"{ov} (overlay of {p}): {e}") from None
            where = f"{p} + {ov}"
    for text in overrides:
        keys, value = parse_override(text)
        d = data
        for k in keys[:-1]:
            d = d.setdefault(k, {})
            if not isinstance(d, dict):
                raise ConfigError(f"override {text!r}: {k} is not a table")
        d[keys[-1]] = value
    return data, where


def load(cls, path: str | Path | None, overrides: typing.Sequence[str] = ()):
    """Load ``cls`` from a TOML file (or defaults when ``path`` is None) plus overrides."""
    data, where = load_data(path, overrides)
    return from_dict(cls, data, where)
