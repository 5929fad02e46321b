"""``hhr study report``: an HTML report with the thesis's tables and plots.

Tables: per-condition mean and SD of every metric with the hypothesis test's
p-value (table 5.1), the hypothesis tests per round (table 7.1), finish time
with preference counts (table 8.1), survey ratings per level (tables 8.2,
8.3), NASA-TLX per condition. Plots (matplotlib, PNG beside the HTML):
boxplots of each metric by condition, by round where the hypotheses test per
round (figs. 7.4, 7.6, 7.7, 8.7, 8.8), and TLX factor bars with the standard
error of the mean (figs. 7.5, 8.9).
"""
from __future__ import annotations

import dataclasses
import datetime
import html
import math
from pathlib import Path
from typing import Any

import numpy as np

from hhr.studies import analysis, storage
from hhr.studies import questionnaires as q
from hhr.studies.design import Study, matches
from hhr.studies.kinds import kind_of


# the thesis's figure each plot corresponds to
FIGURES = {("spray", "tlx_weighted"): "7.4", ("spray", "completion_s"): "7.6", ("spray", "mse"): "7.7",
           ("drawing", "finish_time_s"): "8.7", ("drawing", "tlx_weighted"): "8.8"}


def _fmt(v, digits=3) -> str:
    if v is None:
        return ""
    if isinstance(v, str):
        return html.escape(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if not math.isfinite(v):
        return "–"
    if v != 0 and (abs(v) < 1e-2 or abs(v) >= 1e5):
        return f"{v:.{digits - 1}e}"
    return f"{v:.{digits}g}" if abs(v) < 1 else f"{v:.{max(digits, len(str(int(abs(v)))))}g}"


def _table(head: list[str], rows: list[list], caption: str = "", label: str = "", cls: str = "") -> str:
    """An HTML table; ``label`` is a warning printed above it and first in its caption
    (the simulated-answers label of questionnaire tables)."""
    h = "".join(f"<th>{html.escape(x)}</th>" for x in head)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in r) + "</tr>" for r in rows)
    text = " ".join(x for x in (label, caption) if x)
    cap = f"<caption>{html.escape(text)}</caption>" if text else ""
    above = f'<p class="simlabel">{html.escape(label)}</p>' if label else ""
    c = f' class="{cls}"' if cls else ""
    return f"{above}<table{c}>{cap}<thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>\n"


def simulation_note(study: Study, sd) -> str:
    """What is simulated in this study's data, and how it was modelled ("" if nothing is)."""
    if not sd.simulated:
        return ""
    n_sim = len(sd.simulated)
    n_all = len(sd.participants) + len(sd.incomplete)
    sim = study.simulation
    tlx = sim.get("tlx_mean")
    tlx_s = ", ".join(f"{k} {v:g}" for k, v in tlx.items()) if isinstance(tlx, dict) else ""
    experts = sim.get("expert_fraction")
    return (f"SIMULATED DATA: {n_sim} of {n_all} participants are simulated persons, not people, and all of "
            f"their questionnaire answers are modelled, not measured. The hand's errors come from the study's "
            f"per-condition error figures scaled by a per-person log-normal skill factor (spread of ch. 5's "
            f"absolute position error, CV {0.45:.2f}"
            + (f"; {100 * float(experts):.0f} % experts erring 0.6 times as much" if experts is not None else "")
            + "); the NASA-TLX ratings are drawn around the thesis's own figures"
            + (f" ([simulation].tlx_mean: {tlx_s}; SD {sim.get('tlx_sd', '?')})" if tlx_s else "")
            + ", the pairwise comparisons from a per-person ranking of the scales, the Likert ratings and "
            "preferences from the same user model (hhr.studies.participants). Questionnaire results therefore "
            "restate the model's inputs; only the metrics from the logs are outcomes of the simulated runs.")


def questionnaire_label(sd) -> str:
    if not sd.simulated:
        return ""
    return (f"Simulated answers ({len(sd.simulated)} simulated participants): modelled on the thesis's figures "
            "by hhr.studies.participants, not given by people.")


def thesis_rows(study: Study, sd, tests: list[dict]) -> list[list]:
    """[what, condition/round, ours, thesis, difference, relative] for every figure of the study
    file's [thesis] table that this study also measured."""
    th = study.thesis
    rows = []

    def add(what, where, ours, ref):
        ours = None if ours is None or (isinstance(ours, float) and not math.isfinite(ours)) else float(ours)
        diff = None if ours is None else ours - float(ref)
        rel = None if diff is None or float(ref) == 0 else f"{100 * diff / abs(float(ref)):+.0f} %"
        rows.append([what, where, ours, float(ref), diff, rel])

    def values(metric, sel):
        src = sd.questionnaires if metric.startswith("tlx") else sd.trials
        return np.array([r[metric] for r in src if matches(r["condition"], sel) and metric in r
                         and np.isfinite(r[metric])], float)

    for stat, fn in (("mean", lambda v: v.mean() if len(v) else math.nan),
                     ("sd", lambda v: v.std(ddof=1) if len(v) > 1 else math.nan),
                     ("median", lambda v: float(np.median(v)) if len(v) else math.nan)):
        for metric, per in (th.get(stat) or {}).items():
            for sel, ref in per.items():
                add(f"{metric} {stat}", sel, fn(values(metric, sel)), ref)
    for metric, ref in (th.get("p") or {}).items():
        ps = [t for t in tests if t["metric"] == metric and t.get("task") is None and "p" in t]
        add(f"{metric} p-value", "hypothesis", ps[0]["p"] if ps else None, ref)
    for t_ref in th.get("tests") or []:
        ours = [t for t in tests if t["metric"] == t_ref["metric"] and t["a"] == t_ref["a"]
                and t["b"] == t_ref.get("b", t["b"]) and t.get("task") == t_ref.get("task") and "p" in t]
        where = f"{t_ref['a']} vs {t_ref.get('b', '')}, {t_ref.get('task') or 'all'}"
        if "statistic" in t_ref:
            # the thesis states t as b - a (manual minus assisted); ours is a - b: compare magnitudes
            add(f"{t_ref['metric']} |t|", where, abs(ours[0]["statistic"]) if ours else None, abs(t_ref["statistic"]))
        if "p" in t_ref:
            add(f"{t_ref['metric']} p-value", where, ours[0]["p"] if ours else None, t_ref["p"])
    pref = th.get("preference") or {}
    if pref:
        items = [it for it in study.survey if it.kind == "choice" and set(it.options) >= set(pref)]
        counts = {}
        if items and sd.surveys:
            from hhr.studies.metrics import preference_counts
            counts = preference_counts([sv[items[0].id] for sv in sd.surveys.values() if items[0].id in sv],
                                       items[0].options)
        for sel, ref in pref.items():
            add("user preference (count)", sel, counts.get(sel), ref)
    for item, ref in (th.get("survey") or {}).items():
        vals = [sv[item] for sv in sd.surveys.values() if item in sv]
        add(f"survey {item} mean", "1-5", float(np.mean(vals)) if vals else None, ref)
    return rows


def _boxplot(path: Path, groups: list[tuple[str, list[float]]], title: str, ylabel: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(max(4.0, 0.9 * len(groups) + 1.5), 3.6), dpi=100)
    data = [g[1] if len(g[1]) else [np.nan] for g in groups]
    ax.boxplot(data, showfliers=True)
    ax.set_xticks(range(1, len(groups) + 1), [g[0] for g in groups], rotation=30 if len(groups) > 4 else 0,
                  ha="right" if len(groups) > 4 else "center")
    rng = np.random.default_rng(0)
    for i, values in enumerate(data, 1):
        d = np.asarray(values, float)
        ax.plot(i + rng.uniform(-0.12, 0.12, len(d)), d, ".", color="0.35", alpha=0.7, ms=4)
    ax.set_title(title)
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _tlx_bars(path: Path, qrows: list[dict], conditions: list[tuple[str, str]]):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.5, 3.6), dpi=100)
    width = 0.8 / max(1, len(conditions))
    x = np.arange(len(q.SCALES))
    for k, (label, short) in enumerate(conditions):
        rows = [r for r in qrows if r["condition"] == label]
        means, sems = [], []
        for s in q.SCALES:
            v = np.array([r[f"tlx_{s}"] for r in rows], float)
            means.append(v.mean() if len(v) else np.nan)
            sems.append(v.std(ddof=1) / math.sqrt(len(v)) if len(v) > 1 else 0.0)
        ax.bar(x + (k - (len(conditions) - 1) / 2) * width, means, width, yerr=sems, capsize=2, label=short)
    ax.set_xticks(x, [q.TITLES[s] for s in q.SCALES], rotation=20, ha="right")
    ax.set_ylabel("rating (0-100), mean ± SEM")
    ax.set_title("NASA-TLX factors by condition (unweighted)")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


@dataclasses.dataclass
class _Report:
    """What every section of the report reads: the study, its analysed data and hypothesis tests."""
    study: Study
    sd: analysis.StudyData
    kind: Any                    # the study's kind (hhr.studies.kinds): its metrics, titles, units
    conds: list[tuple[str, str]]   # (condition label, short name) in the study's order
    tests: list[dict]
    qlabel: str                  # the questionnaires' label (simulated answers say so)

    @property
    def labels(self) -> list[str]:
        return [c for c, _ in self.conds]


def build(study: Study, root: Path | None = None, out_dir: Path | None = None, progress: bool = True) -> Path:
    """Analyse the study's stored data and write ``<out_dir>/index.html`` (+ PNGs and data.json)."""
    root = storage.study_root(root)
    sd = analysis.collect(study, root, progress=progress)
    out = Path(out_dir) if out_dir else root / study.id / "report"
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("*.png"):
        old.unlink()
    r = _Report(study, sd, kind_of(study), [(c.label, study.condition_label(c)) for c in study.conditions],
                analysis.test_hypotheses(sd), questionnaire_label(sd))
    trows = thesis_rows(study, sd, r.tests)
    parts = [_metrics_table(r), _thesis_table(r, trows), _tlx_table(r), _tests_table(r), _finish_and_preference(r),
             *_survey_tables(r)]
    figs = _plots(r, out, progress)
    tmp = out / ".index.html.tmp"
    tmp.write_text(_page(r, root, "".join(parts), figs))
    tmp.replace(out / "index.html")
    storage.write_json(out / "data.json", _finite({"trials": sd.trials, "questionnaires": sd.questionnaires,
                                           "surveys": {str(k): v for k, v in sd.surveys.items()},
                                           "tests": r.tests, "problems": sd.problems,
                                           "incomplete": {str(k): v for k, v in sd.incomplete.items()},
                                           "simulated": sorted(sd.simulated), "thesis": trows}))
    return out / "index.html"


def _metrics_table(r: _Report) -> str:
    """Table 5.1 style: every metric by condition, with its hypothesis' p-value."""
    kind, labels, tests = r.kind, r.labels, r.tests
    head = ["Metric", "Units"]
    for _, short in r.conds:
        head += [short, "SD"]
    head += ["p-value", "n"]
    rows = []
    for metric in kind.metrics:
        s = analysis.summary(r.sd.trials, metric, labels)
        ps = [t for t in tests if t["metric"] == metric and t.get("task") is None and "p" in t]
        row = [kind.titles.get(metric, metric), kind.units.get(metric, "")]
        for c in labels:
            row += [s[c][0], s[c][1]]
        row += [ps[0]["p"] if ps else None, sum(s[c][2] for c in labels)]
        rows.append(row)
    sym = {"less": "<", "greater": ">", "two-sided": "≠"}
    hyp = "".join(f"<li>{html.escape(t['metric'])}: {html.escape(t['a'])} {sym[t['alternative']]} "
                  f"{html.escape(t['b'])} ({html.escape(t['test'])}, {html.escape(t['alternative'])})</li>"
                  for t in tests if t.get("task") is None)
    return ("<h2>Metrics by condition</h2>" + _table(head, rows, "Mean and SD over trials; the p-value "
                                                     "of the study's hypothesis on that metric:")
            + (f"<ul class=hyp>{hyp}</ul>" if hyp else ""))


def _thesis_table(r: _Report, trows: list[list]) -> str:
    """The study's figures beside the thesis's."""
    if not trows:
        return ""
    return (f"<h2>Beside the thesis ({html.escape(str(r.study.thesis.get('source', '')))})</h2>"
            + _table(["Figure", "Condition / round", "this study", "thesis", "difference",
                      "relative"], trows, "difference = this study − thesis",
                     label=r.qlabel if any(t[0].startswith(("tlx", "survey", "user pref")) for t in trows)
                     else "", cls="thesis"))


def _tlx_table(r: _Report) -> str:
    """NASA-TLX by condition."""
    if not r.sd.questionnaires:
        return ""
    head = ["Condition", "n", "raw mean", "raw SD", "weighted mean", "weighted SD", "weighted median"]
    rows = []
    for c, short in r.conds:
        v = np.array([q["tlx_raw"] for q in r.sd.questionnaires if q["condition"] == c])
        w = np.array([q["tlx_weighted"] for q in r.sd.questionnaires if q["condition"] == c])
        rows.append([short, len(w), v.mean() if len(v) else math.nan, v.std(ddof=1) if len(v) > 1 else math.nan,
                     w.mean() if len(w) else math.nan, w.std(ddof=1) if len(w) > 1 else math.nan,
                     float(np.median(w)) if len(w) else math.nan])
    return "<h2>NASA-TLX</h2>" + _table(head, rows, "Raw = mean of the six scales; weighted = with "
                                        "the 15 pairwise comparisons", label=r.qlabel, cls="questionnaire")


def _tests_table(r: _Report) -> str:
    """Table 7.1 style: every hypothesis test."""
    if not r.tests:
        return ""
    head = ["Metric", "Round", "a", "b", "Test", "Sided", "n a", "n b", "Statistic", "df", "p-value",
            "Effect", "Effect size", "mean a", "mean b"]
    rows = []
    for t in r.tests:
        if "error" in t:
            rows.append([t["metric"], t["task"] or "all", t["a"], t["b"], t["test"], t["alternative"],
                         None, None, None, None, None, "", t["error"], None, None])
        else:
            rows.append([t["metric"], t["task"] or "all", t["a"], t["b"], t["test"], t["alternative"],
                         t["n_a"], t["n_b"], t["statistic"], t["df"], t["p"], t["effect_name"], t["effect"],
                         t["mean_a"], t["mean_b"]])
    return "<h2>Hypothesis tests</h2>" + _table(head, rows, "t-tests give Cohen's d (independent) or "
                                                "d_z (paired); Wilcoxon the matched-pairs rank-biserial r")


def _finish_and_preference(r: _Report) -> str:
    """Table 8.1 style: finish time with preference counts (drawing studies)."""
    study, labels = r.study, r.labels
    if not (r.kind.metrics and study.kind == "drawing"):
        return ""
    pref_items = [it for it in study.survey if it.kind == "choice" and set(it.options) == set(labels)]
    m0 = r.kind.metrics[0]
    s = analysis.summary(r.sd.trials, m0, labels)
    counts = {}
    if pref_items and r.sd.surveys:
        from hhr.studies.metrics import preference_counts
        counts = preference_counts([sv[pref_items[0].id] for sv in r.sd.surveys.values()
                                    if pref_items[0].id in sv], labels)
    rows = [[short, s[c][0], s[c][1], s[c][2], counts.get(c, None)] for c, short in r.conds]
    return ("<h2>Finish time and preference</h2>" +
            _table(["mode + vis", "mean (s)", "σ (s)", "n", "User preference"], rows,
                   "User preference: from the end-of-study survey", label=r.qlabel, cls="questionnaire"))


def _survey_tables(r: _Report) -> list[str]:
    """Tables 8.2/8.3 style: survey ratings grouped by the factor they rate."""
    study, sd = r.study, r.sd
    lik = [it for it in study.survey if it.kind == "likert" and it.about]
    if not (lik and sd.surveys):
        return []
    from hhr.studies.metrics import rating_summary
    by_factor: dict[str, list] = {}
    for it in lik:
        by_factor.setdefault(next(iter(it.about.split("="))), []).append(it)
    out = []
    for factor, items in by_factor.items():
        levels = sorted({it.about for it in items})
        props = sorted({it.id.split("_", 1)[-1] for it in items}, key=lambda p: [it.id.split("_", 1)[-1] for it in items].index(p))
        head = ["Property"]
        for lv in levels:
            head += [f"{study.level_label(*lv.split('='))} mean", "σ"]
        rows = []
        for prop in props:
            row = [prop]
            for lv in levels:
                its = [it for it in items if it.about == lv and it.id.split("_", 1)[-1] == prop]
                vals = [sv[its[0].id] for sv in sd.surveys.values() if its and its[0].id in sv]
                mu, sg = rating_summary(vals) if vals else (math.nan, math.nan)
                row += [mu, sg]
            rows.append(row)
        out.append(f"<h2>Survey ratings: {html.escape(factor)}</h2>" +
                   _table(head, rows, "1-5, higher is more positive (appendix B)", label=r.qlabel,
                          cls="questionnaire"))
    return out


def _plots(r: _Report, out: Path, progress: bool) -> list[tuple[str, str]]:
    """Boxplots of every metric (by round where the hypotheses test per round) and the TLX bars,
    written into ``out``: (file name, caption) each."""
    from tqdm import tqdm
    study, sd, kind, conds = r.study, r.sd, r.kind, r.conds
    figs: list[tuple[str, str]] = []
    jobs = []
    for metric in kind.metrics:
        by_task = any(h.metric == metric and h.by_task for h in study.hypotheses)
        jobs.append((metric, by_task))
    if sd.questionnaires:
        jobs.append(("tlx_weighted", False))
        jobs.append(("_tlx_bars", False))
    for metric, by_task in tqdm(jobs, desc=f"{study.id}: plots", unit="plot", disable=not progress, leave=False):
        if metric == "_tlx_bars":
            path = out / "tlx_factors.png"
            _tlx_bars(path, sd.questionnaires, conds)
            figs.append((path.name, "NASA-TLX factors by condition, mean ± SEM (figs. 7.5, 8.9)"))
            continue
        rows = sd.questionnaires if metric.startswith("tlx") else sd.trials
        title = "NASA-TLX (weighted)" if metric == "tlx_weighted" else kind.titles.get(metric, metric)
        unit = kind.units.get(metric, "")
        if by_task:
            tasks = [t.id for t in study.tasks]
            groups = [(f"{t}\n{short}", [row[metric] for row in rows if row["task"] == t and row["condition"] == c
                                         and np.isfinite(row[metric])]) for t in tasks for c, short in conds]
        else:
            groups = [(short, [row[metric] for row in rows if row["condition"] == c and np.isfinite(row[metric])])
                      for c, short in conds]
        path = out / f"{metric}.png"
        _boxplot(path, groups, f"{title} by condition" + (" and round" if by_task else ""),
                 f"{title} ({unit})" if unit else title)
        ref = FIGURES.get((study.kind, metric))
        figs.append((path.name, f"{title}, boxplot per " + ("round and condition" if by_task else "condition")
                     + (f" (as fig. {ref})" if ref else "")))
    return figs


def _page(r: _Report, root: Path, sections: str, figs: list[tuple[str, str]]) -> str:
    """The whole HTML page: the simulated/measured label first, the summary, the sections, the plots,
    the orders used and what was left out."""
    study, sd = r.study, r.sd
    n_trials = len(sd.trials)
    orders = study.orders
    used: dict[str, list[int]] = {}
    for pid in sd.participants:
        used.setdefault(" → ".join(study.condition_label(c) for c in study.order_for(pid)), []).append(pid)
    order_rows = [[o, len(p), ", ".join(map(str, p))] for o, p in used.items()]
    problems = "".join(f"<li>{html.escape(p)}</li>" for p in sd.problems) or "<li>none</li>"
    left_out = "".join(f"<li>participant {pid}: {html.escape(why)}</li>" for pid, why in sorted(sd.incomplete.items()))
    note = simulation_note(study, sd)
    first = (f'<p class="simulated" id="simulated"><b>{html.escape(note)}</b></p>' if note else
             '<p class="measured">Participants: real people (no simulated participant in this study\'s data).</p>')
    fig_html = "".join(f'<figure><img src="{n}" alt="{html.escape(c)}"><figcaption>{html.escape(c)}</figcaption></figure>'
                       for n, c in figs)
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>{"SIMULATED: " if note else ""}{html.escape(study.title)}</title>
<style>body{{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em}}
table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #bbb;padding:2px 8px;text-align:right}}
th{{background:#eee}}td:first-child{{text-align:left}}ul.hyp{{font-size:90%;color:#444;margin-top:-0.5em}}caption{{caption-side:bottom;font-size:90%;color:#444;text-align:left}}
figure{{display:inline-block;margin:0.5em}}img{{max-width:100%}}p.simulated,p.simlabel{{background:#fff3cd;border:1px solid #d39e00;padding:4px 8px}}</style></head><body>
{first}
<h1>{html.escape(study.title)}</h1>
<p>Study <b>{html.escape(study.id)}</b> (thesis ch. {html.escape(study.chapter)}): {len(sd.participants)} complete participants
(the statistics are theirs alone; {len(sd.incomplete)} incomplete, listed below),
{n_trials} trials analysed from their logs, {len(sd.questionnaires)} questionnaires, {len(sd.surveys)} surveys.
Counterbalancing: {html.escape(study.counterbalance)} ({len(orders)} orders), trials {html.escape(study.trials_layout)}.
Written {datetime.datetime.now().isoformat(timespec="seconds")} from {html.escape(str(root / study.id))}.
Recorded at project revision(s), from the logs' manifests: {html.escape(", ".join(f"{rev} ({n} trials)" for rev, n in sorted(sd.revisions.items())) or "-")}.</p>
{sections}
<h2>Plots</h2>{fig_html}
<h2>Orders used</h2>{_table(["Order", "participants", "which"], order_rows)}
<h2>Participants left out (not finished; excluded from every statistic)</h2><ul>{left_out or "<li>none</li>"}</ul>
<h2>Trials not analysed</h2><ul>{problems}</ul>
</body></html>
"""


def _finite(x):
    """NaN/inf -> None, so data.json is strict JSON."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
