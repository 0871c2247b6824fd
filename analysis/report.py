"""The report folder: tidy data, Tables I and II, statistics, figures, report.md / report.html.

`build_report(path, out=None, ...)` loads a sessions folder or CSV, evaluates robustness
(cached), runs the statistics and writes:

    tidy.csv          one row per participant x condition (the documented CSV columns)
    table1.csv        Table I: participant x mode successes, Average / SD / Total rows
    table2.csv        Table II: success percentage by skill x mode
    environments.csv  per skill x environment robustness rows (when evaluated)
    stats.json        descriptives, every test (name, statistic, df, p, effect size, n), problems
    *.png             figures
    report.md         the findings, figures linked relatively
    report.html       the same, self-contained (figures embedded as base64)

Default output folder (`default_out`): `<sessions folder>/report/` for a folder of sessions,
`<folder of the CSV>/<csv name>_report/` for a CSV. Never a participant's folder.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import json
import math
from pathlib import Path
from typing import Any, Callable

import pandas as pd

from analysis import figures, stats, tables
from analysis.load import CONDITIONS, MODE_NAMES, TABLE_ORDER, Problem, StudyData, load, session_segments


@dataclasses.dataclass
class Report:
    out: Path
    files: dict[str, Path]
    data: StudyData
    stats: dict[str, Any]
    problems: list[Problem]
    summary: str
    robustness_evaluated: int = 0
    robustness_cached: int = 0


def default_out(path: str | Path) -> Path:
    """Where `study analyze PATH` writes when no --out is given (see module docstring)."""
    path = Path(path)
    if path.is_dir():
        return path / "report"
    return path.parent / f"{path.stem}_report"


def _check_out(out: Path, data: StudyData) -> None:
    if session_segments(out):
        raise ValueError(f"{out} holds a session log: refusing to write a report into a "
                         "participant's folder; choose another --out")
    sources = {Path(s).resolve() for s in data.table["source"].dropna() if Path(str(s)).is_dir()}
    if out.resolve() in sources:
        raise ValueError(f"{out} is a participant's folder; choose another --out")


def build_report(path: str | Path, out: str | Path | None = None, *, n_jobs: int = 1,
                 robustness: bool = True, progress: bool = True, seed: int = 0,
                 evaluator: Callable | None = None) -> Report:
    """Load, evaluate, analyse and write the report folder; returns what was written."""
    from analysis.robustness import evaluate_table

    data = load(path)
    out = Path(out) if out is not None else default_out(path)
    _check_out(out, data)
    out.mkdir(parents=True, exist_ok=True)
    problems = list(data.problems)
    table = data.table
    n_eval = n_cached = 0
    env_rows = pd.DataFrame()
    has_skills = table["skill"].map(lambda s: s is not None).any() if len(table) else False
    if robustness and has_skills:
        run = evaluate_table(table, out / ".cache" / "robustness", n_jobs=n_jobs, progress=progress,
                             seed=seed, evaluator=evaluator)
        table, env_rows, n_eval, n_cached = run.table, run.environments, run.evaluated, run.cached
        problems.extend(run.problems)
    elif not robustness and has_skills and table["env_successes"].isna().all():
        problems.append(Problem("no_robustness", "robustness not evaluated (--no-robustness)"))
    data = dataclasses.replace(data, table=table, problems=problems)

    st = stats.analyze(table, seed=seed)
    st["source"] = str(Path(path))
    st["data_problems"] = [p.to_dict() for p in problems]
    st["robustness_cache"] = {"evaluated": n_eval, "cached": n_cached}

    files: dict[str, Path] = {}
    files["tidy.csv"] = out / "tidy.csv"
    data.export().to_csv(files["tidy.csv"], index=False)
    t1 = tables.table1(table)
    t2 = tables.table2(table)
    files["table1.csv"] = out / "table1.csv"
    t1.to_csv(files["table1.csv"], index=False)
    files["table2.csv"] = out / "table2.csv"
    t2.to_csv(files["table2.csv"], index=False)
    if len(env_rows):
        files["environments.csv"] = out / "environments.csv"
        env_rows.to_csv(files["environments.csv"], index=False)
    files["stats.json"] = out / "stats.json"
    files["stats.json"].write_text(json.dumps(st, indent=2, allow_nan=False) + "\n")
    for p in figures.write_figures(table, out):
        files[p.name] = p

    from analysis import feedback  # issue 13: the live-feedback section (empty without feedback conditions)
    fb_blocks, fb_files = feedback.report_section(path, out, n_jobs=n_jobs, progress=progress, seed=seed,
                                                  robustness=robustness)
    files.update(fb_files)
    blocks = _blocks(data, st, t1, tables.table2(table, with_counts=True), files) + fb_blocks
    files["report.md"] = out / "report.md"
    files["report.md"].write_text(_markdown(blocks))
    files["report.html"] = out / "report.html"
    files["report.html"].write_text(_html(blocks, out))
    summary = terminal_summary(st, problems, out)
    return Report(out, files, data, st, problems, summary, n_eval, n_cached)


# ---------------------------------------------------------------------------------------------
# Text
# ---------------------------------------------------------------------------------------------
def _num(x: Any, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "NA"
    if isinstance(x, list):
        return "[" + ", ".join(_num(v, digits) for v in x) + "]"
    if isinstance(x, float) and x != 0 and abs(x) < 10 ** -digits:
        return f"{x:.2g}"
    return f"{x:.{digits}f}" if isinstance(x, float) else str(x)


def _p(p: Any) -> str:
    if p is None:
        return "NA"
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def _peq(p: Any) -> str:
    """'p = 0.012' or 'p < 0.001'."""
    text = _p(p)
    return f"p {text}" if text.startswith("<") else f"p = {text}"


def _test_line(t: dict | None) -> str:
    if t is None:
        return "not run"
    if t["p_value"] is None:
        return f"{t['name']}: not run ({t['note']})"
    df = t["df"]
    df_s = f"({_num(df, 0) if not isinstance(df, list) else ', '.join(_num(d, 0) for d in df)})" if df is not None else ""
    eff = f", {t['effect_size_name']} = {_num(t['effect_size'])}" if t["effect_size"] is not None else ""
    holm = f" (Holm {_p(t['p_adjusted'])})" if t.get("p_adjusted") is not None else ""
    return (f"{t['name']}: statistic{df_s} = {_num(t['statistic'])}, {_peq(t['p_value'])}{holm}"
            f"{eff}, n = {t['n']}")


def _desc_table(desc: dict, digits: int = 1) -> pd.DataFrame:
    rows = []
    for c in TABLE_ORDER:
        d = desc.get(c)
        if not d:
            continue
        rows.append({"Mode": d["mode"], "n": d["n"], "Mean": _num(d["mean"], digits),
                     "SD": _num(d["sd"], digits),
                     "95 % CI": f"{_num(d['ci95'][0], digits)} to {_num(d['ci95'][1], digits)}",
                     "Median": _num(d["median"], digits)})
    return pd.DataFrame(rows)


def _tests_table(st: dict) -> pd.DataFrame:
    rows = []
    for t in st["tests"]:
        df = t["df"]
        rows.append({"Test": t["name"], "Statistic": _num(t["statistic"]),
                     "df": (", ".join(_num(d, 0) for d in df) if isinstance(df, list)
                            else (_num(df, 0) if df is not None else "")),
                     "p": _p(t["p_value"]), "p (Holm)": _p(t["p_adjusted"]) if t["p_adjusted"] is not None else "",
                     "Effect size": (f"{t['effect_size_name']} = {_num(t['effect_size'])}"
                                     if t["effect_size"] is not None else ""),
                     "95 % CI": ((_num(t["ci95"]) + (" (median diff.)" if t["test"] == "wilcoxon" else ""))
                                 if t["ci95"] else ""), "n": t["n"],
                     "Note": t["note"]})
    return pd.DataFrame(rows)


def _blocks(data: StudyData, st: dict, t1: pd.DataFrame, t2: pd.DataFrame, files: dict) -> list:
    b: list[tuple] = []
    b.append(("h1", "Teaching-method study: analysis report"))
    b.append(("p", f"Source: `{st['source']}` ({data.kind}); {st['n_participants']} participants, "
                   f"{st['n_rows']} participant x condition rows. All numbers below are computed "
                   "from these data."))
    b.append(("h2", "Data problems"))
    if data.problems:
        b.append(("ul", [str(p) + f" [{p.kind}]" for p in data.problems]))
    else:
        b.append(("p", "None: every session was complete." if data.kind == "sessions"
                  else "None: every row of the CSV was complete and valid."))

    b.append(("h2", "Preference"))
    counts = st["preference_counts"]
    b.append(("p", "Which mode would the participant choose for another task: " +
              ", ".join(f"{MODE_NAMES[c]} {counts[MODE_NAMES[c]]}" for c in TABLE_ORDER) +
              f" (n = {sum(counts.values())})."))
    b.append(("ul", [_test_line(stats.find_test(st, "preference: chi-square")),
                     _test_line(stats.find_test(st, "preference: exact"))]))
    for key, title, fig in (("teaching_time_s", "Teaching time (s)", "teaching_time.png"),
                            ("difficulty", "Difficulty (rating)", "difficulty.png")):
        b.append(("h2", title))
        if key in st["descriptives"]:
            b.append(("table", _desc_table(st["descriptives"][key])))
        b.append(("ul", [_test_line(t) for t in st["tests"] if t["name"].startswith(key + ":")]))
        if fig in files:
            b.append(("img", fig, title))

    b.append(("h2", "Constraint robustness"))
    if "robustness_totals" in st:
        tot = st["robustness_totals"]
        b.append(("p", "Planning successes in the task's test environments. Totals: " + "; ".join(
            f"{tot[c]['mode']} {tot[c]['successes']:g}/{tot[c]['total']:g} "
            f"({_num(tot[c]['percent'], 1)} %, 95 % CI {_num(tot[c]['ci95_percent'][0], 1)} to "
            f"{_num(tot[c]['ci95_percent'][1], 1)} %)" for c in TABLE_ORDER) + "."))
        b.append(("table", _desc_table(st["descriptives"]["env_successes"])))
        b.append(("ul", [_test_line(t) for t in st["tests"] if t["name"].startswith("env_successes:")]))
        b.append(("h3", "Table I: successes per participant and mode"))
        b.append(("table", t1))
        b.append(("h3", "Table II: success percentage by skill and mode"))
        b.append(("table", t2))
        kg = st.get("kgui_pre_vs_post")
        if kg:
            b.append(("h3", "K-GUI before vs after the GUI edits"))
            b.append(("p", f"Mean successes before the edits {_num(kg['pre_edit_mean'])} "
                           f"(SD {_num(kg['pre_edit_sd'])}), after {_num(kg['post_edit_mean'])} "
                           f"(SD {_num(kg['post_edit_sd'])}), n = {kg['n']}: {kg['improved']} improved, "
                           f"{kg['worse']} got worse, {kg['same']} unchanged."))
        for fig, title in (("robustness.png", "Robustness per mode"),
                           ("robustness_by_skill.png", "Robustness per skill and mode")):
            if fig in files:
                b.append(("img", fig, title))
    else:
        b.append(("p", "No robustness results (not evaluated, or no skills)."))

    b.append(("h2", "All tests"))
    b.append(("table", _tests_table(st)))
    b.append(("p", "Friedman: scipy.stats.friedmanchisquare on complete cases, Kendall's W = "
                   "chi2 / (n (k - 1)). Repeated-measures ANOVA: statsmodels AnovaRM on complete "
                   "cases, partial eta^2. Wilcoxon: scipy.stats.wilcoxon on pairwise complete "
                   "cases, r = z / sqrt(n), Holm correction over the three pairs. Preference: "
                   "scipy.stats.chisquare against equal counts, Cohen's w; exact multinomial test by "
                   "enumeration. Confidence intervals: t-based for means, Wilson for pooled "
                   "success rates, percentile bootstrap (fixed seed) for Kendall's W and median "
                   "differences."))
    return b


def _markdown(blocks: list) -> str:
    out = []
    for blk in blocks:
        kind = blk[0]
        if kind in ("h1", "h2", "h3"):
            out.append("#" * int(kind[1]) + " " + blk[1])
        elif kind == "p":
            out.append(blk[1])
        elif kind == "ul":
            out.append("\n".join(f"- {x}" for x in blk[1]))
        elif kind == "table":
            out.append(tables.to_markdown(blk[1]) if len(blk[1]) else "(no data)")
        elif kind == "img":
            out.append(f"![{blk[2]}]({blk[1]})")
    return "\n\n".join(out) + "\n"


def _inline(text: str) -> str:
    import re
    esc = html.escape(text)
    return re.sub(r"`([^`]*)`", r"<code>\1</code>", esc)


def _html(blocks: list, out: Path) -> str:
    body = []
    for blk in blocks:
        kind = blk[0]
        if kind in ("h1", "h2", "h3"):
            body.append(f"<{kind}>{_inline(blk[1])}</{kind}>")
        elif kind == "p":
            body.append(f"<p>{_inline(blk[1])}</p>")
        elif kind == "ul":
            body.append("<ul>" + "".join(f"<li>{_inline(x)}</li>" for x in blk[1]) + "</ul>")
        elif kind == "table":
            df = blk[1]
            if not len(df):
                body.append("<p>(no data)</p>")
                continue
            head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
            rows = "".join("<tr>" + "".join(
                f"<td>{html.escape('NA' if isinstance(v, float) and not math.isfinite(v) else (f'{v:.1f}' if isinstance(v, float) else str(v)))}</td>"
                for v in r) + "</tr>" for r in df.itertuples(index=False))
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        elif kind == "img":
            data = base64.b64encode((out / blk[1]).read_bytes()).decode()
            body.append(f'<figure><img alt="{html.escape(blk[2])}" src="data:image/png;base64,{data}">'
                        f"<figcaption>{html.escape(blk[2])} ({html.escape(blk[1])})</figcaption></figure>")
    style = ("body{font-family:system-ui,sans-serif;max-width:1000px;margin:2em auto;padding:0 1em;"
             "color:#222}table{border-collapse:collapse;margin:1em 0;font-size:0.9em}"
             "td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}th{background:#f3f3f3}"
             "img{max-width:100%}code{background:#f3f3f3;padding:0 3px}")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<title>Teaching-method study: analysis report</title>"
            f"<style>{style}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def terminal_summary(st: dict, problems: list[Problem], out: Path) -> str:
    lines = [f"{st['n_participants']} participants, {st['n_rows']} participant x condition rows"]
    counts = st["preference_counts"]
    chi = stats.find_test(st, "preference: chi-square")
    ex = stats.find_test(st, "preference: exact")
    pref = "preference: " + ", ".join(f"{MODE_NAMES[c]} {counts[MODE_NAMES[c]]}" for c in TABLE_ORDER)
    if chi and chi["p_value"] is not None:
        pref += (f"; chi2({chi['df']}) = {chi['statistic']:.2f}, {_peq(chi['p_value'])}"
                 f"; exact multinomial {_peq(ex['p_value'])}")
    lines.append(pref)
    header = f"{'':22s}" + "".join(f"{MODE_NAMES[c]:>14s}" for c in TABLE_ORDER)
    lines.append(header)
    for key, label in (("teaching_time_s", "mean teaching time s"), ("difficulty", "mean difficulty"),
                       ("env_successes", "mean successes")):
        d = st["descriptives"].get(key)
        if not d:
            continue
        lines.append(f"{label:22s}" + "".join(f"{_num(d[c]['mean'], 1):>14s}" for c in TABLE_ORDER))
    if "robustness_totals" in st:
        tot = st["robustness_totals"]
        lines.append(f"{'total successes':22s}" + "".join(
            f"{tot[c]['successes']:g}/{tot[c]['total']:g}".rjust(14) for c in TABLE_ORDER))
    if problems:
        lines.append(f"{len(problems)} data problem(s) (see report.md, 'Data problems'):")
        lines += [f"  - {p}" for p in problems[:8]]
        if len(problems) > 8:
            lines.append(f"  ... and {len(problems) - 8} more")
    lines.append(f"report: {out / 'report.html'} (also report.md, stats.json, table1.csv, table2.csv)")
    return "\n".join(lines)
