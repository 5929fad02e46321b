"""Parser for procman sheriff configs (the standalone procman's grammar).

    cmd "id" { exec = "..."; deputy = "localhost"; auto_respawn = "true";
               stop_signal = 15; stop_time_allowed = 5; }
    group "name" { cmd ... group ... }
    script "name" { start cmd "x" wait "running"; wait ms 500;
                    wait group "g" status "stopped"; run_script "s";
                    stop everything; restart group "g"; }

``#`` starts a comment; strings are double-quoted with ``\\`` escapes;
integers are unquoted. Only what the real sheriff accepts is accepted, so a
config that loads here loads there unchanged. Errors carry file:line:column.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

COMMAND_ATTRIBUTES = {  # name -> token kind, exactly the sheriff's set
    "exec": "string", "deputy": "string", "auto_respawn": "string", "group": "string",
    "stop_signal": "int", "stop_time_allowed": "int",
}


class ProcmanConfigError(ValueError):
    """A config the sheriff would refuse; str() is ``file:line:col: message``."""

    def __init__(self, path: str, line: int, col: int, msg: str):
        super().__init__(f"{path}:{line}:{col}: {msg}")
        self.path, self.line, self.col, self.msg = path, line, col, msg


@dataclasses.dataclass
class Command:
    id: str
    exec: str
    group: str = ""          # "a/b" for nested groups, "" at top level
    deputy: str = "localhost"  # required in a config (the sheriff refuses a command without one)
    auto_respawn: bool = False
    stop_signal: int = 2     # the sheriff's default: SIGINT
    stop_time_allowed: int = 7
    line: int = 0            # where it was defined, for error messages

    def in_group(self, group: str) -> bool:
        return self.group == group or self.group.startswith(group + "/")


@dataclasses.dataclass
class Action:
    kind: str                # start | stop | restart | wait_ms | wait_status | run_script
    ident_type: str = ""     # everything | cmd | group
    ident: str = ""
    wait: str | None = None  # "running" | "stopped" | None
    ms: int = 0
    line: int = 0
    col: int = 0


@dataclasses.dataclass
class Script:
    name: str
    actions: list[Action]
    line: int = 0


@dataclasses.dataclass
class Config:
    path: str
    commands: list[Command]
    scripts: dict[str, Script]
    warnings: list[str] = dataclasses.field(default_factory=list)  # accepted, but likely not meant

    @property
    def groups(self) -> set[str]:
        out = set()
        for c in self.commands:
            parts = c.group.split("/") if c.group else []
            for i in range(1, len(parts) + 1):
                out.add("/".join(parts[:i]))
        return out

    def command(self, cid: str) -> Command:
        for c in self.commands:
            if c.id == cid:
                return c
        raise KeyError(cid)

    def select(self, ident_type: str, ident: str) -> list[Command]:
        if ident_type == "everything":
            return list(self.commands)
        if ident_type == "cmd":
            return [c for c in self.commands if c.id == ident]
        return [c for c in self.commands if c.in_group(ident)]


@dataclasses.dataclass
class _Tok:
    kind: str   # ident string int { } = ; eof
    val: str
    line: int
    col: int


def _tokenize(text: str, path: str) -> list[_Tok]:
    toks: list[_Tok] = []
    i, line, col = 0, 1, 1
    n = len(text)

    def adv(k=1):
        nonlocal i, line, col
        for _ in range(k):
            if text[i] == "\n":
                line, col = line + 1, 1
            else:
                col += 1
            i += 1

    while i < n:
        c = text[i]
        if c.isspace():
            adv()
        elif c == "#":
            while i < n and text[i] != "\n":
                adv()
        elif c in "{}=;":
            toks.append(_Tok(c, c, line, col))
            adv()
        elif c == '"':
            l0, c0 = line, col
            adv()
            buf = []
            while True:
                if i >= n or text[i] == "\n":
                    raise ProcmanConfigError(path, l0, c0, "unterminated string")
                ch = text[i]
                if ch == "\\" and i + 1 < n:
                    adv()
                    ch = {"n": "\n", "r": "\r", "t": "\t"}.get(text[i], text[i])
                    buf.append(ch)
                    adv()
                elif ch == '"':
                    adv()
                    break
                else:
                    buf.append(ch)
                    adv()
            toks.append(_Tok("string", "".join(buf), l0, c0))
        elif c.isalpha() or c == "_":
            l0, c0, s = line, col, i
            while i < n and (text[i].isalnum() or text[i] in "_-"):
                adv()
            toks.append(_Tok("ident", text[s:i], l0, c0))
        elif c.isdigit():
            l0, c0, s = line, col, i
            while i < n and text[i].isdigit():
                adv()
            toks.append(_Tok("int", text[s:i], l0, c0))
        else:
            raise ProcmanConfigError(path, line, col, f"invalid character {c!r}")
    toks.append(_Tok("eof", "", line, col))
    return toks


class _Parser:
    def __init__(self, text: str, path: str):
        self.path = path
        self.toks = _tokenize(text, path)
        self.i = 0
        self.commands: list[Command] = []
        self.scripts: dict[str, Script] = {}
        self.warnings: list[str] = []

    # -- token helpers
    def peek(self) -> _Tok:
        return self.toks[self.i]

    def next(self) -> _Tok:
        t = self.toks[self.i]
        self.i += 1
        return t

    def fail(self, tok: _Tok, msg: str):
        got = "end of file" if tok.kind == "eof" else repr(tok.val)
        raise ProcmanConfigError(self.path, tok.line, tok.col, f"{msg}, got {got}")

    def warn(self, tok: _Tok, msg: str):
        self.warnings.append(f"{self.path}:{tok.line}:{tok.col}: {msg}")

    def expect(self, kind: str, what: str) -> _Tok:
        t = self.next()
        if t.kind != kind:
            self.fail(t, f"expected {what}")
        return t

    def expect_word(self, words: list[str]) -> _Tok:
        t = self.next()
        if t.kind != "ident" or t.val not in words:
            self.fail(t, "expected one of " + ", ".join(words))
        return t

    # -- grammar
    def parse(self) -> Config:
        while self.peek().kind != "eof":
            t = self.expect_word(["cmd", "group", "script"])
            if t.val == "cmd":
                self.command("", t)
            elif t.val == "group":
                self.group("")
            else:
                self.script(t)
        self.check_ids()
        return Config(self.path, self.commands, self.scripts, self.warnings)

    def group(self, parent: str):
        name_tok = self.expect("string", "group name string")
        name = name_tok.val
        if "/" in name:
            self.fail(name_tok, "'/' is not allowed in a group name")
        if not name.strip():
            self.fail(name_tok, "empty group name")
        full = f"{parent}/{name}" if parent else name
        self.expect("{", "'{'")
        while self.peek().kind == "ident":
            t = self.expect_word(["cmd", "group"])
            if t.val == "cmd":
                self.command(full, t)
            else:
                self.group(full)
        self.expect("}", "'}' or cmd or group")

    def command(self, group: str, start: _Tok):
        cid = ""
        if self.peek().kind == "string":
            id_tok = self.next()
            cid = id_tok.val
            if "/" in cid:
                self.fail(id_tok, "'/' is not allowed in a command id")
        self.expect("{", "'{'")
        attrs: dict[str, str | int | None] = {}
        while self.peek().kind == "ident":
            name_tok = self.next()
            name = name_tok.val
            if name not in COMMAND_ATTRIBUTES:
                self.fail(name_tok, "unknown command attribute (known: " + ", ".join(COMMAND_ATTRIBUTES) + ")")
            if name in attrs:
                # The sheriff keeps the last value; say so, since it is rarely meant.
                self.warn(name_tok, f"attribute {name} given twice: the last value wins (as in procman)")
            self.expect("=", "'='")
            kind = COMMAND_ATTRIBUTES[name]
            if kind == "string":
                val_tok = self.expect("string", f"a quoted string for {name}")
                value: str | int | None = val_tok.val
            else:
                val_tok = self.expect("int", f"an unquoted integer for {name}")
                value = int(val_tok.val)
                if value < 1:
                    self.fail(val_tok, f"{name} must be at least 1")
            if name == "group":
                # procman's parser overwrites it with the enclosing group: the command
                # stays where it is written.
                self.warn(name_tok, f"group = {value!r} is ignored by procman (the command stays in "
                                    f"{group or 'no group'!r}): write the command inside group {value!r} {{ ... }}")
                value = None
            elif name == "auto_respawn" and str(value).lower() not in ("true", "yes", "false", "no"):
                self.warn(val_tok, f"auto_respawn = {value!r} means false to procman (true: \"true\" or \"yes\")")
            attrs[name] = value
            self.expect(";", "';'")
        self.expect("}", "'}' or an attribute")
        # The sheriff's load_config refuses these (sheriff.py _add_command).
        if not attrs.get("exec"):
            raise ProcmanConfigError(self.path, start.line, start.col,
                                     f"command {cid!r} has no exec (procman: Invalid command)")
        if not cid:
            raise ProcmanConfigError(self.path, start.line, start.col,
                                     f"command with exec {attrs['exec']!r} has no id: write cmd \"ID\" {{ ... }}"
                                     " (procman: Invalid command id)")
        if not attrs.get("deputy"):
            raise ProcmanConfigError(self.path, start.line, start.col,
                                     f"command {cid!r} has no deputy: add deputy = \"localhost\"; or the host's "
                                     "deputy id (procman: Invalid deputy)")
        self.commands.append(Command(
            id=cid, exec=str(attrs["exec"]), group=group,
            deputy=str(attrs["deputy"]),
            auto_respawn=str(attrs.get("auto_respawn", "")).lower() in ("true", "yes"),
            stop_signal=int(attrs.get("stop_signal") or 2),          # an int attribute is >= 1 when given
            stop_time_allowed=int(attrs.get("stop_time_allowed") or 7),
            line=start.line))

    def script(self, start: _Tok):
        name_tok = self.expect("string", "script name string")
        if name_tok.val in self.scripts:
            self.fail(name_tok, f"script {name_tok.val!r} defined twice")
        self.expect("{", "'{'")
        actions: list[Action] = []
        while self.peek().kind == "ident":
            t = self.expect_word(["start", "stop", "restart", "wait", "run_script"])
            if t.val in ("start", "stop", "restart"):
                it = self.expect_word(["everything", "cmd", "group"])
                ident = "" if it.val == "everything" else self.expect("string", f"{it.val} name string").val
                wait = None
                if self.peek().kind == "ident":
                    self.expect_word(["wait"])
                    w = self.expect("string", 'wait status "running" or "stopped"')
                    if w.val not in ("running", "stopped"):
                        self.fail(w, 'expected "running" or "stopped"')
                    wait = w.val
                actions.append(Action(t.val, it.val, ident, wait, line=t.line, col=t.col))
            elif t.val == "wait":
                wt = self.expect_word(["ms", "cmd", "group"])
                if wt.val == "ms":
                    ms = int(self.expect("int", "a delay in milliseconds").val)
                    actions.append(Action("wait_ms", ms=ms, line=t.line, col=t.col))
                else:
                    ident = self.expect("string", f"{wt.val} name string").val
                    self.expect_word(["status"])
                    w = self.expect("string", '"running" or "stopped"')
                    if w.val not in ("running", "stopped"):
                        self.fail(w, 'expected "running" or "stopped"')
                    actions.append(Action("wait_status", wt.val, ident, w.val, line=t.line, col=t.col))
            else:
                ident = self.expect("string", "script name string").val
                actions.append(Action("run_script", "script", ident, line=t.line, col=t.col))
            self.expect(";", "';'")
        self.expect("}", "'}' or a script action")
        self.scripts[name_tok.val] = Script(name_tok.val, actions, start.line)

    def check_ids(self):
        seen: dict[str, Command] = {}
        for c in self.commands:
            if c.id in seen:
                raise ProcmanConfigError(self.path, c.line, 1,
                                         f"command id {c.id!r} also defined on line {seen[c.id].line}")
            seen[c.id] = c
        groups = Config(self.path, self.commands, {}).groups
        for s in self.scripts.values():
            for a in s.actions:
                bad = None
                if a.ident_type == "cmd" and a.ident not in seen:
                    bad = f"no command {a.ident!r}"
                elif a.ident_type == "group" and a.ident not in groups:
                    bad = f"no group {a.ident!r}"
                elif a.kind == "run_script" and a.ident not in self.scripts:
                    bad = f"no script {a.ident!r}"
                if bad:
                    raise ProcmanConfigError(self.path, a.line, a.col, f"script {s.name!r}: {bad}")
        for s in self.scripts.values():
            self.check_loop(s, [])

    def check_loop(self, s: Script, path: list[str]):
        """procman refuses a script that eventually runs itself ("Infinite loop")."""
        for a in s.actions:
            if a.kind != "run_script":
                continue
            if a.ident in path + [s.name]:
                chain = " -> ".join(path + [s.name, a.ident])
                raise ProcmanConfigError(self.path, a.line, a.col,
                                         f"script {s.name!r}: infinite loop: {chain} (procman refuses it too)")
            self.check_loop(self.scripts[a.ident], path + [s.name])


def parse(text: str, path: str = "<config>") -> Config:
    return _Parser(text, path).parse()


def load(path: str | Path) -> Config:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ProcmanConfigError(str(p), 0, 0, f"cannot read: {e.strerror}") from None
    return parse(text, str(p))


def separate_args(exec_str: str) -> list[str]:
    """Words of an exec string exactly as procman's deputy separates them (its
    ArgSeparator): whitespace separates, ``'…'``/``"…"`` group and may sit inside a
    word, a backslash takes the next character literally. Its bug included: a final
    word of one character is dropped (see ``dropped_final_word``)."""
    out: list[str] = []
    n, pos = len(exec_str), 0
    while True:
        # skip leading whitespace (reads one character past it)
        c = ""
        while pos < n:
            c = exec_str[pos]
            pos += 1
            if not c.isspace():
                break
        else:
            c = ""
        if pos >= n:          # the deputy's `if (!HasChar()) return false;`: drops a last 1-char word
            return out
        arg: list[str] = []
        quote = ""
        while True:
            if c == "\\":
                if pos < n:
                    arg.append(exec_str[pos])
                    pos += 1
                else:
                    arg.append("\\")
            elif not quote and c in "'\"":
                quote = c
            elif quote and c == quote:
                quote = ""
            elif not quote and c.isspace():
                break
            else:
                arg.append(c)
            if pos >= n:
                break
            c = exec_str[pos]
            pos += 1
        out.append("".join(arg))


def dropped_final_word(exec_str: str) -> str | None:
    """The last word procman's deputy would drop from this exec string (its bug with a
    final one-character word), or None."""
    got, meant = separate_args(exec_str), separate_args(exec_str + " ")
    return meant[-1] if len(meant) > len(got) else None


def with_args(config: Config, extra: dict[str, str]) -> Config:
    """A copy of ``config`` with text appended to some commands' exec strings.

    This is how a run passes optional options (``hhr rig run --args planner='--set x=1'``):
    the committed config stays complete on its own, and the derived config is what
    runs, here or (written with ``dump``) under procman's sheriff."""
    ids = {c.id for c in config.commands}
    unknown = sorted(set(extra) - ids)
    if unknown:
        raise KeyError(f"{config.path}: no command {', '.join(map(repr, unknown))} to add arguments to "
                       f"(have: {', '.join(sorted(ids))})")
    cmds = [dataclasses.replace(c, exec=f"{c.exec} {extra[c.id]}".strip()) if extra.get(c.id, "").strip() else c
            for c in config.commands]
    for c in cmds:
        if extra.get(c.id, "").strip() and (w := dropped_final_word(c.exec)) is not None:
            raise ValueError(f"{config.path}: arguments for {c.id!r} ({extra[c.id].strip()!r}) end in the "
                             f"one-character word {w!r}, which procman's deputy drops; write it joined "
                             f"to its option (--port=0) or quoted")
    return Config(config.path, cmds, dict(config.scripts), list(config.warnings))


def _q(text: str) -> str:
    """A string literal procman's tokenizer reads back as ``text``."""
    out = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\t", "\\t").replace("\r", "\\r")
    return f'"{out}"'


def dump(config: Config) -> str:
    """The config in procman's grammar (parse(dump(c)) gives c back; the sheriff reads it)."""
    tree: dict = {"cmds": [], "groups": {}}
    for c in config.commands:
        node = tree
        for part in c.group.split("/") if c.group else []:
            node = node["groups"].setdefault(part, {"cmds": [], "groups": {}})
        node["cmds"].append(c)
    lines: list[str] = []

    def emit(node, indent):
        pad = "    " * indent
        for c in node["cmds"]:
            lines.append(f"{pad}cmd {_q(c.id)} {{")
            lines.append(f"{pad}    exec = {_q(c.exec)};")
            lines.append(f"{pad}    deputy = {_q(c.deputy)};")
            lines.append(f"{pad}    auto_respawn = {_q('true' if c.auto_respawn else 'false')};")
            lines.append(f"{pad}    stop_signal = {c.stop_signal};")
            lines.append(f"{pad}    stop_time_allowed = {c.stop_time_allowed};")
            lines.append(f"{pad}}}")
        for name, sub in node["groups"].items():
            lines.append(f"{pad}group {_q(name)} {{")
            emit(sub, indent + 1)
            lines.append(f"{pad}}}")

    emit(tree, 0)
    for s in config.scripts.values():
        lines.append(f"script {_q(s.name)} {{")
        for a in s.actions:
            if a.kind in ("start", "stop", "restart"):
                what = "everything" if a.ident_type == "everything" else f"{a.ident_type} {_q(a.ident)}"
                wait = f" wait {_q(a.wait)}" if a.wait else ""
                lines.append(f"    {a.kind} {what}{wait};")
            elif a.kind == "wait_ms":
                lines.append(f"    wait ms {a.ms};")
            elif a.kind == "wait_status":
                lines.append(f"    wait {a.ident_type} {_q(a.ident)} status {_q(a.wait or '')};")   # set by the parser
            elif a.kind == "run_script":
                lines.append(f"    run_script {_q(a.ident)};")
        lines.append("}")
    return "\n".join(lines) + "\n"
