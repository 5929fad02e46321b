"""A study definition: factors and levels, tasks, participants, counterbalancing.

A study is a TOML file under ``config/studies/`` (see README.md there for the
keys). ``load(path)`` checks every key and returns a ``Study``; ``Study.plan(n)``
gives participant ``n``'s trials in order. Participants get their condition
order by index: ``orders[n % len(orders)]``, so a study whose participant count
is a multiple of the number of orders uses each order equally often.

Counterbalancing schemes (``design.counterbalance``):

* ``permutations``: every order of the conditions (3 modes -> 6 orders, ch. 7;
  2 visualisations -> 2 orders, ch. 5's "half detailed first").
* ``crossover``: orders of the conditions of a factorial design in which only
  one factor changes between consecutive trials (the Hamiltonian paths of the
  condition graph; the 2x2 of ch. 8 has 8).
* ``latin``: a balanced Latin square (Williams design): each condition once in
  each position, and each condition follows each other equally often (n orders
  for an even number of conditions, 2n for odd).

How tasks meet conditions (``design.trials``):

* ``task-major``: each task done under every condition in the participant's
  order before the next task (ch. 5: each trajectory with both visualisations,
  alternating);
* ``condition-major``: a block per condition with every task, tasks in the same
  order in every block (ch. 7: three patterns per assistance mode);
* ``paired``: trial i uses task i in its fixed order, so the task-condition
  pairings rotate with the orders (ch. 8: one phrase per mode).
"""
from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

from hhr.config import ConfigError, read_toml

COUNTERBALANCE = ("permutations", "crossover", "latin")
TRIALS = ("task-major", "condition-major", "paired")
QUESTIONNAIRE_WHEN = ("trial", "block", "none")
KINDS = ("compliance", "spray", "drawing")


@dataclasses.dataclass(frozen=True)
class Factor:
    name: str
    levels: tuple[str, ...]
    labels: dict            # level -> short label for tables (e.g. "HM")


@dataclasses.dataclass(frozen=True)
class Condition:
    """One combination of factor levels, e.g. (("vis", "heatmap"), ("control", "robot"))."""
    levels: tuple[tuple[str, str], ...]

    @property
    def label(self) -> str:
        """The TRIAL event's condition string: ``factor=level,factor=level``."""
        return ",".join(f"{f}={lv}" for f, lv in self.levels)

    def level(self, factor: str) -> str:
        return dict(self.levels)[factor]

    def differs_in(self, other: "Condition") -> int:
        return sum(a != b for a, b in zip(self.levels, other.levels))


@dataclasses.dataclass(frozen=True)
class Task:
    id: str
    title: str
    params: dict            # kind-specific (compliance: line_from, line_to, speed_mps, ...)
    sim: dict               # flattened hhr-sim overrides for this task
    env: dict


@dataclasses.dataclass(frozen=True)
class Trial:
    index: int
    condition: Condition
    task: Task
    block: int              # consecutive trials with the same condition share a block
    questionnaire: bool     # collect the TLX after this trial


@dataclasses.dataclass(frozen=True)
class SurveyItem:
    id: str
    text: str
    kind: str               # likert (1-5) | choice
    options: tuple[str, ...]
    about: str              # the factor level the item rates ("" if none), for tables 8.2/8.3


@dataclasses.dataclass(frozen=True)
class Hypothesis:
    metric: str
    a: str                  # condition selector "factor=level[,factor=level]"
    b: str
    test: str               # ttest_ind | ttest_rel | wilcoxon
    alternative: str        # two-sided | less | greater (a vs b)
    by_task: bool           # one test per task (table 7.1's rounds)
    text: str


@dataclasses.dataclass(frozen=True)
class Study:
    id: str
    title: str
    chapter: str
    kind: str
    path: str
    participants: int
    factors: tuple[Factor, ...]
    tasks: tuple[Task, ...]
    counterbalance: str
    trials_layout: str
    tlx: str
    level_sim: dict         # (factor, level) -> flattened sim overrides
    level_env: dict         # (factor, level) -> env
    rig: str
    script: str
    until_exit: str
    clock_channel: str
    max_trial_s: float
    sim_config: str
    requires: tuple[str, ...]   # programs the rig needs (checked before a run)
    sim_command: str            # the rig command running hhr-sim: its --config becomes the trial's world
    append_env: tuple[str, ...] # env keys whose level and task values are joined (e.g. planner options)
    survey: tuple[SurveyItem, ...]
    hypotheses: tuple[Hypothesis, ...]
    analysis: dict
    simulation: dict
    thesis: dict = dataclasses.field(default_factory=dict)  # the thesis's figures, set beside ours in the report
    args_env: dict = dataclasses.field(default_factory=dict)  # rig command -> env key whose value is appended to its exec

    # -- conditions and orders ------------------------------------------------
    @property
    def conditions(self) -> list[Condition]:
        names = [f.name for f in self.factors]
        return [Condition(tuple(zip(names, combo))) for combo in itertools.product(*(f.levels for f in self.factors))]

    @property
    def orders(self) -> list[tuple[Condition, ...]]:
        return counterbalance_orders(self.conditions, self.counterbalance)

    def order_for(self, participant: int) -> tuple[Condition, ...]:
        if participant < 0:
            raise ValueError(f"participant index must be >= 0, got {participant}")
        orders = self.orders
        return orders[participant % len(orders)]

    def plan(self, participant: int) -> list[Trial]:
        """Participant ``participant``'s trials, in the order they are run."""
        order = self.order_for(participant)
        pairs: list[tuple[Condition, Task]] = []
        if self.trials_layout == "task-major":
            pairs = [(c, t) for t in self.tasks for c in order]
        elif self.trials_layout == "condition-major":
            pairs = [(c, t) for c in order for t in self.tasks]
        else:  # paired
            pairs = list(zip(order, self.tasks))
        trials = []
        block = -1
        for i, (c, t) in enumerate(pairs):
            if i == 0 or c != pairs[i - 1][0]:
                block += 1
            last_of_block = i == len(pairs) - 1 or pairs[i + 1][0] != c
            q = self.tlx == "trial" or (self.tlx == "block" and last_of_block)
            trials.append(Trial(i, c, t, block, q))
        return trials

    def level_label(self, factor: str, level: str) -> str:
        for f in self.factors:
            if f.name == factor:
                return f.labels.get(level, level)
        return level

    def condition_label(self, c: Condition) -> str:
        """Short label for tables and plots, e.g. "HM + RC"."""
        return " + ".join(self.level_label(f, lv) for f, lv in c.levels)

    def task(self, task_id: str) -> Task:
        for t in self.tasks:
            if t.id == task_id:
                return t
        raise KeyError(task_id)


def parse_selector(text: str) -> dict[str, str]:
    """``"vis=heatmap,control=robot"`` -> {"vis": "heatmap", "control": "robot"}."""
    out = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        if "=" not in part:
            raise ValueError(f"condition selector {text!r}: expected factor=level, got {part!r}")
        k, v = part.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def matches(condition_label: str, selector: str) -> bool:
    have = parse_selector(condition_label)
    return all(have.get(k) == v for k, v in parse_selector(selector).items())


# -- counterbalancing ---------------------------------------------------------
def counterbalance_orders(conditions: list[Condition], scheme: str) -> list[tuple[Condition, ...]]:
    if scheme == "permutations":
        if len(conditions) > 6:
            raise ValueError(f"permutations of {len(conditions)} conditions is {math.factorial(len(conditions))} "
                             "orders: use latin")
        return [tuple(p) for p in itertools.permutations(conditions)]
    if scheme == "crossover":
        return one_change_orders(conditions)
    if scheme == "latin":
        return [tuple(conditions[i] for i in row) for row in balanced_latin_square(len(conditions))]
    raise ValueError(f"counterbalance {scheme!r}: expected one of {', '.join(COUNTERBALANCE)}")


def one_change_orders(conditions: list[Condition]) -> list[tuple[Condition, ...]]:
    """Every order visiting each condition once with exactly one factor changing per step."""
    n = len(conditions)
    out: list[tuple[Condition, ...]] = []

    def extend(path: list[int]):
        if len(path) == n:
            out.append(tuple(conditions[i] for i in path))
            return
        for j in range(n):
            if j not in path and conditions[path[-1]].differs_in(conditions[j]) == 1:
                extend(path + [j])

    for s in range(n):
        extend([s])
    if not out:
        raise ValueError("crossover: no order changes only one factor between consecutive trials")
    return out


def balanced_latin_square(n: int) -> list[list[int]]:
    """Williams' design: rows are orders of 0..n-1. Row r of the first square is
    r, r+1, r-1, r+2, r-2, ... (mod n); for odd n the mirrored rows are added so
    first-order carry-over is balanced."""
    if n < 1:
        raise ValueError("latin square needs at least one condition")
    rows = []
    for r in range(n):
        row, up, down = [], 0, 0
        for k in range(n):
            if k == 0:
                v = 0
            elif k % 2 == 1:
                up += 1
                v = up
            else:
                down += 1
                v = -down
            row.append((r + v) % n)
        rows.append(row)
    if n % 2 == 1:
        rows += [list(reversed(r)) for r in rows]
    return rows


# -- loading ------------------------------------------------------------------
def flatten(d: dict, prefix: str = "") -> dict:
    """{"hand": {"error": {"pos_dev_m": 1}}} -> {"hand.error.pos_dev_m": 1}; dotted keys pass through."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


class _Reader:
    """Reads one table, remembering which keys were used, so unknown keys are errors."""

    def __init__(self, data, where: str):
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected a table, got {type(data).__name__}")
        self.data, self.where = data, where
        self.used: set[str] = set()

    def get(self, key, tp, default=dataclasses.MISSING):
        self.used.add(key)
        if key not in self.data:
            if default is dataclasses.MISSING:
                raise ConfigError(f"{self.where}: missing required key {key!r}")
            return default
        v = self.data[key]
        ok = isinstance(v, tp) and not (tp in (int, float, (int, float)) and isinstance(v, bool))
        if not ok:
            name = tp.__name__ if isinstance(tp, type) else "/".join(t.__name__ for t in tp)
            raise ConfigError(f"{self.where}.{key}: expected {name}, got {v!r}")
        return v

    def done(self):
        unknown = set(self.data) - self.used
        if unknown:
            raise ConfigError(f"{self.where}: unknown key(s) {', '.join(sorted(unknown))}")


def load(path: str | Path) -> Study:
    return from_dict(read_toml(path, "study file"), str(Path(path)))


def from_dict(data: dict, where: str = "study") -> Study:
    top = _Reader(data, where)
    s = _Reader(top.get("study", dict), f"{where}: [study]")
    sid = s.get("id", str)
    title = s.get("title", str, sid)
    chapter = str(s.get("chapter", (str, int), ""))
    kind = s.get("kind", str)
    if kind not in KINDS:
        raise ConfigError(f"{where}: [study].kind {kind!r}: expected one of {', '.join(KINDS)}")
    participants = s.get("participants", int)
    if participants < 1:
        raise ConfigError(f"{where}: [study].participants must be >= 1, got {participants}")
    s.done()

    factors = []
    level_sim, level_env = {}, {}
    for i, fd in enumerate(top.get("factor", list)):
        fr = _Reader(fd, f"{where}: [[factor]] {i}")
        name = fr.get("name", str)
        levels = fr.get("levels", list)
        if len(levels) < 2 or not all(isinstance(x, str) and x for x in levels) or len(set(levels)) != len(levels):
            raise ConfigError(f"{fr.where}.levels: expected at least two distinct level names, got {levels!r}")
        if any("," in x or "=" in x for x in levels + [name]):
            raise ConfigError(f"{fr.where}: factor and level names may not contain ',' or '='")
        labels = fr.get("labels", dict, {})
        if set(labels) - set(levels):
            raise ConfigError(f"{fr.where}.labels: unknown level(s) {sorted(set(labels) - set(levels))}")
        for lv, spec in fr.get("level", dict, {}).items():
            if lv not in levels:
                raise ConfigError(f"{fr.where}.level.{lv}: not one of the levels {levels}")
            lr = _Reader(spec, f"{fr.where}.level.{lv}")
            level_sim[(name, lv)] = flatten(lr.get("sim", dict, {}))
            level_env[(name, lv)] = {k: str(v) for k, v in lr.get("env", dict, {}).items()}
            lr.done()
        fr.done()
        factors.append(Factor(name, tuple(levels), dict(labels)))
    if not factors:
        raise ConfigError(f"{where}: at least one [[factor]] is needed")
    if len({f.name for f in factors}) != len(factors):
        raise ConfigError(f"{where}: factor names must be distinct")

    tasks = []
    for i, td in enumerate(top.get("task", list)):
        tr = _Reader(td, f"{where}: [[task]] {i}")
        tid = tr.get("id", str)
        ttitle = tr.get("title", str, tid)
        sim = flatten(tr.get("sim", dict, {}))
        env = {k: str(v) for k, v in tr.get("env", dict, {}).items()}
        params = {k: v for k, v in td.items() if k not in ("id", "title", "sim", "env")}
        tr.used.update(params)
        tr.done()
        tasks.append(Task(tid, ttitle, params, sim, env))
    if not tasks:
        raise ConfigError(f"{where}: at least one [[task]] is needed")
    if len({t.id for t in tasks}) != len(tasks):
        raise ConfigError(f"{where}: task ids must be distinct")

    d = _Reader(top.get("design", dict), f"{where}: [design]")
    cb = d.get("counterbalance", str)
    if cb not in COUNTERBALANCE:
        raise ConfigError(f"{d.where}.counterbalance {cb!r}: expected one of {', '.join(COUNTERBALANCE)}")
    layout = d.get("trials", str)
    if layout not in TRIALS:
        raise ConfigError(f"{d.where}.trials {layout!r}: expected one of {', '.join(TRIALS)}")
    tlx = d.get("tlx", str, "none")
    if tlx not in QUESTIONNAIRE_WHEN:
        raise ConfigError(f"{d.where}.tlx {tlx!r}: expected one of {', '.join(QUESTIONNAIRE_WHEN)}")
    d.done()

    r = _Reader(top.get("rig", dict), f"{where}: [rig]")
    rig = r.get("config", str)
    script = r.get("script", str, "")
    until_exit = r.get("until_exit", str, "")
    clock = r.get("clock_channel", str, "IMU")
    max_trial_s = float(r.get("max_trial_s", (int, float), 600.0))
    sim_config = r.get("sim_config", str, "")
    requires = tuple(r.get("requires", list, []))
    sim_command = r.get("sim_command", str, "")
    append_env = tuple(r.get("append_env", list, []))
    args_env = {str(k): str(v) for k, v in r.get("args_env", dict, {}).items()}
    if max_trial_s <= 0:
        raise ConfigError(f"{r.where}.max_trial_s must be > 0")
    r.done()

    survey = []
    for i, sd in enumerate(top.get("survey", list, [])):
        sr = _Reader(sd, f"{where}: [[survey]] {i}")
        k = sr.get("kind", str, "likert")
        if k not in ("likert", "choice"):
            raise ConfigError(f"{sr.where}.kind {k!r}: expected likert or choice")
        opts = tuple(sr.get("options", list, []))
        if k == "choice" and len(opts) < 2:
            raise ConfigError(f"{sr.where}.options: a choice needs at least two options")
        item = SurveyItem(sr.get("id", str), sr.get("text", str), k, opts, sr.get("about", str, ""))
        sr.done()
        survey.append(item)
    if len({x.id for x in survey}) != len(survey):
        raise ConfigError(f"{where}: survey item ids must be distinct")

    hyps = []
    fnames = {f.name: f for f in factors}
    for i, hd in enumerate(top.get("hypothesis", list, [])):
        hr = _Reader(hd, f"{where}: [[hypothesis]] {i}")
        h = Hypothesis(hr.get("metric", str), hr.get("a", str), hr.get("b", str), hr.get("test", str),
                       hr.get("alternative", str, "two-sided"), hr.get("by_task", bool, False),
                       hr.get("text", str, ""))
        hr.done()
        if h.test not in ("ttest_ind", "ttest_rel", "wilcoxon"):
            raise ConfigError(f"{hr.where}.test {h.test!r}: expected ttest_ind, ttest_rel or wilcoxon")
        if h.alternative not in ("two-sided", "less", "greater"):
            raise ConfigError(f"{hr.where}.alternative {h.alternative!r}: expected two-sided, less or greater")
        for sel in (h.a, h.b):
            try:
                parsed = parse_selector(sel)
            except ValueError as e:
                raise ConfigError(f"{hr.where}: {e}") from None
            for fk, lv in parsed.items():
                if fk not in fnames or lv not in fnames[fk].levels:
                    raise ConfigError(f"{hr.where}: {sel!r}: no factor {fk!r} with level {lv!r}")
        hyps.append(h)

    analysis = top.get("analysis", dict, {})
    simulation = top.get("simulation", dict, {})
    thesis = top.get("thesis", dict, {})
    top.done()
    study = Study(sid, title, chapter, kind, where, participants, tuple(factors), tuple(tasks), cb, layout, tlx,
                  level_sim, level_env, rig, script, until_exit, clock, max_trial_s, sim_config, requires,
                  sim_command, append_env, tuple(survey), tuple(hyps), analysis, simulation, thesis, args_env)
    try:
        orders = study.orders
    except ValueError as e:
        raise ConfigError(f"{where}: [design]: {e}") from None
    if layout == "paired" and len(tasks) != len(study.conditions):
        raise ConfigError(f"{where}: [design].trials = \"paired\" needs one task per condition "
                          f"({len(study.conditions)}), got {len(tasks)}")
    if participants % len(orders) != 0:
        # allowed (a real study may lose a participant), but the counterbalancing is then uneven
        pass
    return study


def find(name_or_path: str, root: Path | None = None) -> Path:
    """A study by id (config/studies/<id>.toml) or by path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    from hhr import REPO_ROOT
    return (root or REPO_ROOT) / "config" / "studies" / f"{name_or_path}.toml"
