"""JSON Schemas for the hhr LCM types, generated from ``lcmtypes/*.lcm``.

Each ``.lcm`` file is parsed for its struct, fields, array sizes, constants and
``//`` comments; the comments (units, frames) become the schema's
``description``s, and a field whose comment names ``the STATUS_* constants``
lists them. The same parse gives a converter from a decoded LCM message (the
bindings lcm-gen writes at build time) to the JSON object the schema describes,
so a Foxglove panel or any JSON reader sees every field by its ``.lcm`` name.

JSON has no NaN or infinity: a non-finite float field is written as ``null``
(the schema allows ``null`` for every float field and says so).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

LCMTYPES_DIR = Path(__file__).resolve().parents[3] / "lcmtypes"

_INT_RANGE = {"int8_t": (-2 ** 7, 2 ** 7 - 1), "int16_t": (-2 ** 15, 2 ** 15 - 1),
              "int32_t": (-2 ** 31, 2 ** 31 - 1), "int64_t": (-2 ** 63, 2 ** 63 - 1), "byte": (0, 255)}
_FLOATS = {"float", "double"}
PRIMITIVES = set(_INT_RANGE) | _FLOATS | {"boolean", "string"}


class LcmParseError(ValueError):
    """A .lcm file this parser cannot read; the message names the file and line."""


@dataclass
class LcmField:
    type: str                  # primitive name, or a struct's short name
    name: str
    dims: list[str]            # each an int literal (fixed) or another field's name (variable)
    comment: str = ""


@dataclass
class LcmConst:
    type: str
    name: str
    value: str
    comment: str = ""


@dataclass
class LcmStruct:
    package: str
    name: str
    comment: str = ""
    fields: list[LcmField] = field(default_factory=list)
    consts: list[LcmConst] = field(default_factory=list)
    source: str = ""

    @property
    def full_name(self) -> str:
        return f"{self.package}.{self.name}" if self.package else self.name


_FIELD = re.compile(r"^\s*([A-Za-z_][\w.]*)\s+([A-Za-z_]\w*)\s*((?:\[\s*\w+\s*\]\s*)*);\s*(?://+\s*(.*))?$")
_CONST = re.compile(r"^\s*const\s+(\w+)\s+([A-Za-z_]\w*)\s*=\s*([^;]+);\s*(?://+\s*(.*))?$")


def parse_lcm(text: str, where: str = "<lcm>") -> list[LcmStruct]:
    """Structs of one .lcm source (line oriented: one field or const per line, as hhr's files are)."""
    package = ""
    structs: list[LcmStruct] = []
    pending: list[str] = []     # comment lines just above a struct
    cur: LcmStruct | None = None
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line:
            if cur is None:
                pending = []
            continue
        if cur is None:
            if line.startswith("//"):
                pending.append(line.lstrip("/").strip())
            elif m := re.match(r"package\s+([\w.]+)\s*;", line):
                package = m.group(1)
            elif m := re.match(r"struct\s+(\w+)\s*(\{)?", line):
                cur = LcmStruct(package, m.group(1), " ".join(pending), source=where)
                pending = []
            elif line == "{":
                continue
            else:
                raise LcmParseError(f"{where}:{n}: expected package, struct or comment, got {line!r}")
            continue
        if line in ("{",):
            continue
        if line.startswith("}"):
            structs.append(cur)
            cur = None
            continue
        if line.startswith("//"):
            continue
        if m := _CONST.match(line):
            cur.consts.append(LcmConst(m.group(1), m.group(2), m.group(3).strip(), (m.group(4) or "").strip()))
        elif m := _FIELD.match(line):
            dims = re.findall(r"\[\s*(\w+)\s*\]", m.group(3) or "")
            cur.fields.append(LcmField(m.group(1), m.group(2), dims, (m.group(4) or "").strip()))
        else:
            raise LcmParseError(f"{where}:{n}: cannot read field {line!r}")
    if cur is not None:
        raise LcmParseError(f"{where}: struct {cur.name} is not closed")
    return structs


def load_structs(lcm_dir: Path | str = LCMTYPES_DIR) -> dict[str, LcmStruct]:
    """Every struct of ``lcm_dir/*.lcm`` by short name (``state2_t``), and of its subfolders
    (other packages' wire types, e.g. procman's ``procman_lcm/``) by full name (``procman_lcm.output_t``)."""
    out: dict[str, LcmStruct] = {}
    files = sorted(Path(lcm_dir).glob("*.lcm"))
    if not files:
        raise LcmParseError(f"no .lcm files in {lcm_dir}")
    for p in files:
        for s in parse_lcm(p.read_text(), p.name):
            out[s.name] = s
    for p in sorted(Path(lcm_dir).glob("*/*.lcm")):
        for s in parse_lcm(p.read_text(), f"{p.parent.name}/{p.name}"):
            out[s.full_name] = s
    return out


def _short(type_name: str) -> str:
    return type_name.rsplit(".", 1)[-1]


def resolve(type_name: str, package: str, structs: dict[str, LcmStruct]) -> LcmStruct | None:
    """The struct a field's type names, as lcm-gen resolves it: an unqualified name is in the
    field's own package (procman_lcm.cmd_desired_t's ``cmd_t`` is procman_lcm.cmd_t); hhr's
    own types are kept by short name."""
    for key in (type_name if "." in type_name else f"{package}.{type_name}", type_name, _short(type_name)):
        st = structs.get(key)
        if st is not None and (st.package == package or "." in type_name or key == type_name):
            return st
    return None


def _element_schema(f: LcmField, structs: dict[str, LcmStruct], defs: dict, package: str = "hhr") -> dict:
    t = f.type
    if t in _INT_RANGE:
        lo, hi = _INT_RANGE[t]
        return {"type": "integer", "minimum": lo, "maximum": hi}
    if t in _FLOATS:
        return {"type": ["number", "null"]}
    if t == "boolean":
        return {"type": "boolean"}
    if t == "string":
        return {"type": "string"}
    s = resolve(t, package, structs)
    if s is None:
        raise LcmParseError(f"field {f.name}: unknown type {t}")
    if s.name not in defs:
        defs[s.name] = None   # recursion guard
        defs[s.name] = _struct_schema(s, structs, defs)
    return {"$ref": f"#/$defs/{s.name}"}


def _field_description(f: LcmField, s: LcmStruct) -> str:
    d = f.comment
    m = re.search(r"\b([A-Z][A-Z0-9]*_)\*", d)
    if m:
        consts = [c for c in s.consts if c.name.startswith(m.group(1))]
        if consts:
            d += " (" + ", ".join(f"{c.value} = {c.name}" + (f": {c.comment}" if c.comment else "")
                                  for c in consts) + ")"
    if f.type in _FLOATS:
        d += " [null = NaN or infinity]"
    return d.strip()


def _struct_schema(s: LcmStruct, structs: dict[str, LcmStruct], defs: dict) -> dict:
    props = {}
    for f in s.fields:
        sch = _element_schema(f, structs, defs, s.package)
        for d in reversed(f.dims):
            arr: dict = {"type": "array", "items": sch}
            if d.isdigit():
                arr["minItems"] = arr["maxItems"] = int(d)
            else:
                arr["description"] = f"length {d}"
            sch = arr
        sch = dict(sch)
        desc = _field_description(f, s)
        if desc:
            sch["description"] = desc if "description" not in sch else f"{desc} ({sch['description']})"
        props[f.name] = sch
    return {"type": "object", "title": s.full_name, "description": s.comment, "properties": props,
            "required": [f.name for f in s.fields], "additionalProperties": False}


def json_schema(s: LcmStruct, structs: dict[str, LcmStruct]) -> dict:
    """The JSON Schema (draft 2020-12) of one LCM struct; nested structs go to ``$defs``."""
    defs: dict = {}
    sch = _struct_schema(s, structs, defs)
    out = {"$schema": "https://json-schema.org/draft/2020-12/schema", **sch}
    if s.consts:
        out["$comment"] = "constants: " + ", ".join(f"{c.name} = {c.value}" for c in s.consts)
    if defs:
        out["$defs"] = defs
    return out


# --- decoded message -> JSON ---------------------------------------------------

def make_to_dict(s: LcmStruct, structs: dict[str, LcmStruct], _cache: dict | None = None):
    """A function: decoded lcm-gen message of ``s`` -> dict matching ``json_schema(s)``.

    Generated once per type (a flat expression per field), because exporting a
    long log calls it millions of times. Floats stay Python floats (non-finite
    ones are mapped to None by ``dumps``, not here).
    """
    cache = {} if _cache is None else _cache
    if s.name in cache:
        return cache[s.name]
    env: dict = {}
    parts = []
    for i, f in enumerate(s.fields):
        acc = f"m.{f.name}"
        if f.type in PRIMITIVES:
            if f.type == "byte":
                expr = f"list({acc})" if f.dims else acc
            elif f.dims:
                expr = acc if len(f.dims) == 1 else f"_deep({acc})"   # orjson writes tuples as arrays
            else:
                expr = acc
        else:
            sub = resolve(f.type, s.package, structs)
            if sub is None:
                raise LcmParseError(f"{s.full_name}.{f.name}: unknown type {f.type}")
            cache[s.name] = None
            env[f"_c{i}"] = make_to_dict(sub, structs, cache)
            expr = f"_c{i}({acc})" if not f.dims else f"_map(_c{i}, {acc})"
        parts.append(f"{f.name!r}: {expr}")
    env["_deep"] = _deep
    env["_map"] = _map
    src = f"def to_dict(m):\n    return {{{', '.join(parts)}}}\n"
    exec(compile(src, f"<to_dict {s.full_name}>", "exec"), env)
    cache[s.name] = env["to_dict"]
    return env["to_dict"]


def _deep(v):
    return [_deep(x) for x in v] if isinstance(v, (list, tuple)) else v


def _map(fn, v):
    return [_map(fn, x) for x in v] if isinstance(v, (list, tuple)) else fn(v)


def dumps(d: dict) -> bytes:
    """Compact UTF-8 JSON (orjson: shortest round-trip floats); NaN and infinities become null."""
    return _orjson_dumps(d)


from orjson import dumps as _orjson_dumps  # noqa: E402  (kept beside its one use)


# --- LCM payload -> dict, without the bindings' objects ----------------------------

_FMT = {"int8_t": "b", "int16_t": "h", "int32_t": "i", "int64_t": "q", "float": "f", "double": "d",
        "boolean": "?", "byte": "B"}


class Record(dict):
    """A decoded message as a dict that also reads as attributes (``m.pos``), like a binding's object."""
    __slots__ = ()

    def __getattr__(self, k):
        try:
            return self[k]
        except KeyError:
            raise AttributeError(k) from None


def make_decoder(s: LcmStruct):
    """A function: LCM payload (fingerprint first) -> ``Record`` of ``s``, or None if ``s`` needs the
    bindings (nested structs, multi-dimensional arrays).

    The same layout lcm-gen decodes (big-endian, strings as int32 length with a NUL,
    booleans as int8, variable arrays sized by an earlier field), with one
    ``struct.unpack_from`` per run of fixed-size fields: 5x cheaper than the
    binding's decode plus ``make_to_dict`` on a state2_t. Raises struct.error or
    ValueError on a truncated payload. Tests check it field for field against lcm-gen.
    """
    if any(f.type not in PRIMITIVES or len(f.dims) > 1 for f in s.fields):
        return None
    import struct
    env: dict = {"Record": Record, "_unpack": struct.unpack_from, "_I": struct.Struct(">I").unpack_from}
    lines = ["def decode(b):", "    o = 8", "    d = Record()"]
    run: list[tuple[str, str, int]] = []   # (name, format char, count or 0 for a scalar)

    def flush():
        if not run:
            return
        fmt = ">" + "".join(f"{n}{c}" if n else c for _, c, n in run)
        k = len(env)
        env[f"_S{k}"] = struct.Struct(fmt)
        lines.append(f"    v = _S{k}.unpack_from(b, o); o += {struct.calcsize(fmt)}")
        i = 0
        for name, c, n in run:
            if n == 0:
                lines.append(f"    d[{name!r}] = v[{i}]")
                i += 1
            elif c == "B":
                lines.append(f"    d[{name!r}] = list(v[{i}:{i + n}])")
                i += n
            else:
                lines.append(f"    d[{name!r}] = v[{i}:{i + n}]")
                i += n
        run.clear()

    def read_string(target: str):
        lines.append("    n = _I(b, o)[0]; o += 4")
        lines.append("    if o + n > len(b) or n < 1: raise ValueError('truncated string')")
        lines.append(f"    {target}b[o:o + n - 1].decode('utf-8', 'replace'); o += n")

    for f in s.fields:
        dim = f.dims[0] if f.dims else None
        if f.type == "string":
            flush()
            if dim is None:
                read_string(f"d[{f.name!r}] = ")
            else:
                count = dim if dim.isdigit() else f"d[{dim!r}]"
                lines.append("    a = []")
                lines.append(f"    for _ in range({count}):")
                lines.append("        n = _I(b, o)[0]; o += 4")
                lines.append("        if o + n > len(b) or n < 1: raise ValueError('truncated string')")
                lines.append("        a.append(b[o:o + n - 1].decode('utf-8', 'replace')); o += n")
                lines.append(f"    d[{f.name!r}] = a")
            continue
        c = _FMT[f.type]
        if dim is None:
            run.append((f.name, c, 0))
        elif dim.isdigit():
            run.append((f.name, c, int(dim)))
        else:
            flush()
            size = struct.calcsize(c)
            lines.append(f"    k = d[{dim!r}]")
            lines.append(f"    if k < 0: raise ValueError('negative length {dim}')")
            conv = "list(" if c == "B" else "("
            lines.append(f"    d[{f.name!r}] = {conv}_unpack('>%d{c}' % k, b, o)); o += k * {size}")
    flush()
    lines.append("    return d")
    src = "\n".join(lines) + "\n"
    exec(compile(src, f"<decode {s.full_name}>", "exec"), env)
    return env["decode"]


# --- the compiled writer's schema (hhr_mcap.Writer.add_lcm_route, hhr_mcap.LcmCodec) ---------------

def native_spec(s: LcmStruct, structs: dict[str, LcmStruct]) -> list[list[tuple[str, str, int, list[int]]]]:
    """``s`` for hhr_mcap's LCM walker: a list of structs (``s`` first, then the nested ones), each a
    list of fields (name, primitive type or "" for a struct, that struct's index, dims: n >= 0
    fixed, -(k+1) sized by field k of the same struct)."""
    order: list[LcmStruct] = [s]
    index = {id(s): 0}
    out: list = []
    i = 0
    while i < len(order):
        st = order[i]
        names = {f.name: k for k, f in enumerate(st.fields)}
        fields = []
        for f in st.fields:
            dims = []
            for d in f.dims:
                if d.isdigit():
                    dims.append(int(d))
                elif d in names and names[d] < names[f.name]:
                    dims.append(-(names[d] + 1))
                else:
                    raise LcmParseError(f"{st.full_name}.{f.name}: length {d} is not an earlier field")
            if f.type in PRIMITIVES:
                fields.append((f.name, f.type, -1, dims))
            else:
                sub = resolve(f.type, st.package, structs)
                if sub is None:
                    raise LcmParseError(f"{st.full_name}.{f.name}: unknown type {f.type}")
                if id(sub) not in index:
                    index[id(sub)] = len(order)
                    order.append(sub)
                fields.append((f.name, "", index[id(sub)], dims))
        out.append(fields)
        i += 1
    return out
