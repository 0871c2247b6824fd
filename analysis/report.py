"""The report folder: tidy data, Tables I and II, statistics, figures, report.md / report.html.

`build_report(path, out=None, ...)` loads a sessions folder or CSV, evaluates robustness
(cached in the user's cache folder, shared by every report), runs the statistics the design and
its analysis plan call for and writes:

    tidy.csv            one row per participant x condition (the documented CSV columns)
    table1.csv/.tex     Table I (display strings; LaTeX booktabs); table1_counts.csv: integers
    table2.csv/.tex     Table II: percent and integer counts per task x condition; LaTeX
    environments.csv    per skill x environment robustness rows (when evaluated)
    stats.json          design, plan, descriptives, every test (role, APA string), order models
    <figure>.png/.pdf/.svg and <figure>_wide.*   figures at 3.5 in and 7 in
    report.md           the findings: primary results first, then secondary and exploratory
    report.html         the same, self-contained (figures embedded)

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
from typing import Any, Callable, Sequence

import pandas as pd

from analysis import between, condition_task, figures, stats, survival, tables
from analysis import apa
from analysis.apa import p as apa_p
from analysis.design import Design
from analysis.load import AnalysisInputError, Problem, StudyData, load, session_segments

#: how many problems of one kind report.md lists (stats.json has them all)
REPORT_PROBLEMS_PER_KIND = 40


@dataclasses.dataclass
class Report:
    """What `study analyze` wrote: the report folder, its files by name, the data, stats.json's content,
    the data problems, the terminal summary, and how many skills were evaluated or read from the cache."""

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
        raise AnalysisInputError(f"{out} holds a session log: refusing to write a report into a "
                                 "participant's folder; choose another --out")
    sources = {Path(s).resolve() for s in data.table["source"].dropna() if Path(str(s)).is_dir()}
    if out.resolve() in sources:
        raise AnalysisInputError(f"{out} is a participant's folder; choose another --out")
    _check_report_names(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise AnalysisInputError(f"cannot write the report into {out}: {e.strerror or e}. Fix: "
                                 "choose a folder you can write to with --out DIR") from None


#: what a report folder holds (report.md/html, stats.json, tables, figures): written only as regular files
REPORT_SUFFIXES = (".md", ".html", ".json", ".csv", ".tex", ".png", ".pdf", ".svg")


def _check_report_names(out: Path) -> None:
    """Refuse a report folder where a name the report writes is a device, FIFO, socket or symlink:
    the report replaces its own files from an earlier run, and nothing else."""
    from ckf.file_kinds import refusal

    try:
        entries = sorted(out.iterdir()) if out.is_dir() and not out.is_symlink() else []
    except OSError:
        return  # the write probe below names the problem
    for p in entries:
        if p.suffix.lower() in REPORT_SUFFIXES and (p.is_symlink() or not p.is_dir()):
            why = refusal(p, overwrite=True)
            if why is not None:
                raise AnalysisInputError(f"{why} (in the report folder --out {out})")


def check_measures(data: StudyData, measures: Sequence[str] | None) -> list[str]:
    """The measures to analyse; AnalysisInputError naming a measure that has no data at all."""
    t = data.table
    if not len(t):
        why = "; ".join(str(p) for p in data.problems[:5]) + ("; ..." if len(data.problems) > 5 else "")
        raise AnalysisInputError(f"{data.source}: no participant x condition row could be read"
                                 + (f" ({why})" if why else "") + "; nothing to analyse")
    design = data.design
    known = [m.key for m in design.measures()] + ["env_successes", "env_task_successes", "preference"]
    asked = list(measures) if measures else None
    if asked:
        bad = [m for m in asked if m not in known]
        if bad:
            raise AnalysisInputError(f"--measures: unknown {', '.join(bad)}; this study's measures "
                                     f"are {', '.join(known)}")
    empty = []
    for key in asked or [m.key for m in design.measures()] + (["preference"] if design.has_preference else []):
        if not data.has_column(key) or key not in t:
            if not asked:
                continue          # a CSV analyses the measures it has columns for
            empty.append(key)
        elif key == "preference":
            if not t[key].notna().any():
                empty.append(key)
        elif not stats.has_data(t, key):
            empty.append(key)
    if empty:
        raise AnalysisInputError(f"{data.source}: no data for {', '.join(empty)} (every "
                                 "participant's value is missing; see the data problems). Fix: "
                                 "supply the values, or analyse the other measures with --measures "
                                 + ",".join(k for k in known if k not in empty and
                                            (stats.has_data(t, k) if k != "preference"
                                             else t[k].notna().any())))
    return asked or known


def build_report(path: str | Path, out: str | Path | None = None, *, n_jobs: int = 1,
                 robustness: bool = True, progress: bool = True, seed: int = 0,
                 evaluator: Callable | None = None, protocol: Any = None,
                 cache_dir: str | Path | None = None, use_cache: bool = True,
                 measures: Sequence[str] | None = None,
                 figure_formats: Sequence[str] = figures.FORMATS, exclude: Sequence[str] = ()) -> Report:
    """Load, evaluate, analyse and write the report folder; returns what was written.
    `exclude`: "ID=reason" values (analysis.exclusions; an exclusions.toml beside the data too)."""
    from analysis import exclusions
    from analysis.robustness import default_cache_dir, evaluate_table

    data = load(path, protocol)
    out = Path(out) if out is not None else default_out(path)
    excl = exclusions.gather(path, exclude)
    excluded, excl_summary = None, None
    if excl:   # left out of everything below; written to excluded.csv with the reasons
        kept, excluded, excl_summary = exclusions.apply(data.table, excl)
        data = dataclasses.replace(data, table=kept)
    keep = check_measures(data, measures)
    _check_out(out, data)
    problems = list(data.problems)
    table = data.table
    n_eval = n_cached = 0
    env_rows = pd.DataFrame()
    has_skills = table["skill"].map(lambda s: s is not None).any() if len(table) else False
    cache = (Path(cache_dir) if cache_dir else default_cache_dir()) if use_cache else None
    if robustness and has_skills:
        run = evaluate_table(table, cache, n_jobs=n_jobs, progress=progress, seed=seed,
                             evaluator=evaluator, measure=data.design.plan_or_default().task_measure,
                             goal_params=data.design.plan_or_default().goal_params)
        table, env_rows, n_eval, n_cached = run.table, run.environments, run.evaluated, run.cached
        problems.extend(run.problems)
    elif not robustness and has_skills and table["env_successes"].isna().all():
        problems.append(Problem("no_robustness", "robustness not evaluated (--no-robustness)"))
    if measures:   # only the measures asked for: the others' values are left out
        table = table.copy()
        for k in [m.key for m in data.design.measures()] + ["env_successes", "env_task_successes"]:
            if k not in keep and k in table:
                table[k] = float("nan")
        if "preference" not in keep:
            table["preference"] = None
    data = dataclasses.replace(data, table=table, problems=problems)
    design = data.design

    st = stats.analyze(table, design, seed=seed, n_jobs=n_jobs)   # the model fits in parallel
    st["source"] = str(Path(path))
    from study.versions import versions
    st["software"] = versions()   # the platform and library versions that made these numbers
    st["data_problems"] = [p.to_dict() for p in problems]
    if excl_summary is not None:
        st["exclusions"] = excl_summary
    st["robustness_cache"] = {"evaluated": n_eval, "cached": n_cached,
                              "folder": str(cache) if cache else None}
    from analysis import execution  # issue 21: planning vs executed task success (None without physics)
    st["execution"] = execution.analyze(env_rows)

    files: dict[str, Path] = {}
    # tasks crossed with conditions: Table I and the per-condition figures take one value per
    # participant x condition (the mean over its tasks, summed counts); Table II and the per-task
    # figure the runs (analysis.condition_task)
    cells = (condition_task.cells(table, design)
             if condition_task.crossed(design) or condition_task.several_runs(table) else table)
    try:
        files.update(_write_tables(data, design, table, out, env_rows, cells))
        from analysis import sidecar   # the design beside tidy.csv: it re-analyses alone
        analysed = list(st["measures"]) + (["preference"] if any(t["measure"] == "preference"
                                                                  for t in st["tests"]) else [])
        side = sidecar.write(out, design, "tidy.csv", excl_summary, analysed)
        if side is not None:
            files[sidecar.FILE_NAME] = side
        if excluded is not None:
            files["excluded.csv"] = out / "excluded.csv"
            reasons = excluded["exclusion_reason"]
            dataclasses.replace(data, table=excluded.drop(columns="exclusion_reason")).export() \
                .assign(exclusion_reason=reasons.to_numpy()).to_csv(files["excluded.csv"], index=False)
        files["stats.json"] = out / "stats.json"
        files["stats.json"].write_text(json.dumps(st, indent=2, allow_nan=False) + "\n")
        files.update(_write_data_dictionary(design, table, st, problems, out, files))
        figs = figures.write_figures(cells, design, out, tuple(figure_formats), runs=table)
        if "survival" in st:   # Kaplan-Meier curves of the censored teaching times
            figs.update(survival.write_figures(st["survival"], design, out, tuple(figure_formats)))
        for paths in figs.values():
            for p in paths:
                files[p.name] = p
        from analysis import feedback  # issue 13: the live-feedback section (empty without feedback conditions)
        fb_blocks, fb_files = feedback.report_section(path, out, table=table, cache_dir=cache, n_jobs=n_jobs,
                                                      progress=progress, seed=seed, robustness=robustness)
        files.update(fb_files)
        blocks = _blocks(data, st, tables.table1(cells, design),
                         tables.table2(table, design, with_counts=True), files) + fb_blocks
        blocks += execution.blocks(st["execution"], design)
        files["report.md"] = out / "report.md"
        files["report.md"].write_text(_markdown(blocks))
        files["report.html"] = out / "report.html"
        files["report.html"].write_text(_html(blocks, out))
    except OSError as e:
        raise AnalysisInputError(f"writing the report into {out} failed: {e.strerror or e} "
                                 f"({getattr(e, 'filename', '') or ''}). Files written before are "
                                 "intact. Fix: free space or choose another --out") from None
    summary = terminal_summary(st, problems, out, design)
    return Report(out, files, data, st, problems, summary, n_eval, n_cached)


def _write_tables(data: StudyData, design: Design, table: pd.DataFrame, out: Path,
                  env_rows: pd.DataFrame, cells: pd.DataFrame | None = None) -> dict[str, Path]:
    files = {}
    cells = table if cells is None else cells
    files["tidy.csv"] = out / "tidy.csv"
    data.export().to_csv(files["tidy.csv"], index=False)
    if table["env_successes"].notna().any():
        t1 = tables.table1(cells, design)
        files["table1.csv"] = out / "table1.csv"
        t1.to_csv(files["table1.csv"], index=False)
        files["table1_counts.csv"] = out / "table1_counts.csv"
        tables.table1_numeric(cells, design).to_csv(files["table1_counts.csv"])
        files["table1.tex"] = out / "table1.tex"
        files["table1.tex"].write_text(tables.to_latex(t1, design.profile.table1_title,
                                                       "tab:robustness-participants", 3))
        t2 = tables.table2_counts(table, design)
        files["table2.csv"] = out / "table2.csv"
        t2.to_csv(files["table2.csv"], index=False)
        files["table2.tex"] = out / "table2.tex"
        files["table2.tex"].write_text(tables.to_latex(tables.table2(table, design, with_counts=True),
                                                       design.profile.table2_title,
                                                       "tab:robustness-tasks"))
    if len(env_rows):
        files["environments.csv"] = out / "environments.csv"
        env_rows.to_csv(files["environments.csv"], index=False)
    return files


def _write_data_dictionary(design: Design, table: pd.DataFrame, st: dict, problems: list[Problem],
                           out: Path, files: dict[str, Path]) -> dict[str, Path]:
    """participants.csv (one row each) and codebook.csv (every column of every CSV written)."""
    from analysis import codebook

    new = {"participants.csv": out / "participants.csv", "codebook.csv": out / "codebook.csv"}
    codebook.participants(table, design, st, problems).to_csv(new["participants.csv"], index=False)
    frames = {name: pd.read_csv(p, keep_default_na=True, low_memory=False)
              for name, p in list(files.items()) + [("participants.csv", new["participants.csv"])]
              if name.endswith(".csv")}
    codebook.codebook(frames, design).to_csv(new["codebook.csv"], index=False)
    return new


# ---------------------------------------------------------------------------------------------
# Text
# ---------------------------------------------------------------------------------------------
def _num(x: Any, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "NA"
    if isinstance(x, list):
        return "[" + ", ".join(_num(v, digits) for v in x) + "]"
    if isinstance(x, float) and abs(x) < 1e-9:  # numerically zero (e.g. a fitted -1.5e-14)
        x = 0.0
    if isinstance(x, float) and x != 0 and abs(x) < 10 ** -digits:
        return f"{x:.2g}"
    return f"{x:.{digits}f}" if isinstance(x, float) else str(x)


def _between_sentence(bt: dict) -> str:
    """Who is in which level of the between-subjects factor (what the mixed ANOVA compares)."""
    levels = ", ".join(f"{lv['name']} ({lv['id']}) n = {lv['n']}" if lv["name"] != lv["id"]
                       else f"{lv['id']} n = {lv['n']}" for lv in bt["levels"])
    missing = (f"; {bt['missing']} participant(s) have no recorded level and are left out of the "
               "mixed ANOVA" if bt["missing"] else "")
    return (f"Between-subjects factor `{bt['factor']}` (each participant is in one level): "
            f"{levels}{missing}.")


def _by_level(st: dict, key: str, order: Sequence[str], design: Design) -> list[tuple]:
    """Mean (SD), n per level x condition: the cells the mixed ANOVA's terms compare."""
    bt = st["between"]
    rows = []
    for lv in bt["levels"]:
        d = bt["descriptives"].get(key, {}).get(lv["id"], {})
        row = {bt["factor"]: lv["name"]}
        for c in order:
            cell = d.get(c) or {}
            row[design.cname(c)] = (f"{_num(cell.get('mean'), 1)} ({_num(cell.get('sd'), 1)}), "
                                    f"n = {cell.get('n', 0)}" if cell.get("n") else "NA")
        rows.append(row)
    return [("p", f"By {bt['factor']}: mean (SD), n per condition."), ("table", pd.DataFrame(rows))]


def _test_line(t: dict | None) -> str:
    if t is None:
        return "not run"
    role = f"[{t['role']}] "
    if t["p_value"] is None:
        return f"{role}{t['name']}: not run ({t['note']})"
    line = f"{role}{t['name']}: {t['apa']}"
    if "n = " not in t["apa"] and "N = " not in t["apa"]:
        line += f"; n = {t['n']}"
    if t.get("note"):
        line += f" ({t['note']})"
    return line


def _desc_table(desc: dict, order: Sequence[str], digits: int = 1) -> pd.DataFrame:
    rows = []
    for c in order:
        d = desc.get(c)
        if not d:
            continue
        rows.append({"Condition": d["mode"], "n": d["n"], "Mean": _num(d["mean"], digits),
                     "SD": _num(d["sd"], digits),
                     "95 % CI of mean": f"{_num(d['ci95'][0], digits)} to {_num(d['ci95'][1], digits)}",
                     "Median": _num(d["median"], digits),
                     "IQR": f"{_num(d['q1'], digits)} to {_num(d['q3'], digits)}"})
    return pd.DataFrame(rows)


def _tests_table(st: dict) -> pd.DataFrame:
    rows = []
    for t in st["tests"]:
        df = t["df"]
        rows.append({"Role": t["role"], "Test": t["name"], "Statistic": _num(t["statistic"]),
                     "df": (", ".join(_num(d, 2) for d in df) if isinstance(df, list)
                            else (_num(df, 0) if df is not None else "")),
                     "p": _bare_p(t["p_value"]),
                     "p (Holm)": _bare_p(t["p_adjusted"]) if t["p_adjusted"] is not None else "",
                     "Effect size": (f"{t['effect_size_name']} = {_num(t['effect_size'])}"
                                     + (f" {_num(t['ci95'])}" if t["ci95"] else "")
                                     if t["effect_size"] is not None else ""),
                     "Estimate": (f"{_num(t['estimate'])} {_num(t['estimate_ci'])}"
                                  if t.get("estimate") is not None else ""),
                     "n": t["n"], "Note": t["note"]})
    return pd.DataFrame(rows)


def _bare_p(p: float | None) -> str:
    """'.082', '< .001', '> .999' (APA style, for a table column headed p)."""
    return "NA" if p is None else apa.bare_p(p)


def _problem_lines(problems: list[Problem]) -> list[str]:
    by: dict[str, list[Problem]] = {}
    for p in problems:
        by.setdefault(p.kind, []).append(p)
    lines = []
    for kind, ps in by.items():
        for p in ps[:REPORT_PROBLEMS_PER_KIND]:
            lines.append(f"{p} [{kind}]")
        if len(ps) > REPORT_PROBLEMS_PER_KIND:
            lines.append(f"... and {len(ps) - REPORT_PROBLEMS_PER_KIND} more [{kind}] (all in stats.json)")
    return lines


def _fig(files: dict, name: str) -> str | None:
    return f"{name}.png" if f"{name}.png" in files else None


def _blocks(data: StudyData, st: dict, t1: pd.DataFrame, t2: pd.DataFrame, files: dict) -> list:
    design = data.design
    order = list(design.display_order)
    b: list[tuple] = []
    b.append(("h1", f"{design.name or 'Study'}: analysis report"))
    b.append(("p", f"Source: `{st['source']}` ({data.kind}); {st['n_participants']} participants, "
                   f"{st['n_rows']} participant x condition rows. Design from {design.source}: "
                   f"conditions {', '.join(f'{c.name} ({c.id})' for c in design.conditions)}; tasks "
                   f"{', '.join(design.tasks)}; teaching limit "
                   f"{_num(design.teaching_limit_s, 0) + ' s' if design.teaching_limit_s else 'not known'}; "
                   f"instruments {', '.join(design.instruments_before + design.instruments_after + design.instruments_final) or 'none'}. "
                   "All numbers below are computed from these data."))
    if st.get("software"):
        sw = st["software"]
        b.append(("p", f"Computed by ckf-study {sw['ckf-study']} on Python {sw['python']} ({sw['platform']}) "
                       "with " + ", ".join(f"{k} {v}" for k, v in sw.items()
                                            if k not in ("ckf-study", "python", "platform", "machine",
                                                         "implementation") and v != "not installed")
                       + "."))
    if "between" in st:
        b.append(("p", _between_sentence(st["between"])))
    if "condition_task" in st:
        b.append(("p", _condition_task_sentence(st["condition_task"])))
    if "exclusions" in st:
        from analysis.exclusions import report_lines
        b.append(("h2", "Exclusions"))
        b.append(("p", "Participants the experimenter excluded (their data are kept, in excluded.csv and "
                       "their session folders, and left out of every table, test and figure below):"))
        b.append(("ul", report_lines(st["exclusions"])))
    b.append(("h2", "Data problems"))
    if data.problems:
        b.append(("ul", _problem_lines(data.problems)))
    else:
        b.append(("p", "None: every session was complete." if data.kind == "sessions"
                  else "None: every row of the CSV was complete and valid."))

    # -- the analysis plan and its primary results
    plan = st["plan"]
    b.append(("h2", "Primary results (the analysis plan)"))
    b.append(("p", ("The protocol declares the analysis plan below ([analysis] table): each "
                    "measure's primary test and alpha. Every other test in this report is "
                    "secondary (another test of a planned measure) or exploratory (a measure or "
                    "analysis the plan does not name) and is not corrected across measures. "
                    + (f"The primary tests are Holm-corrected across the plan's primary tests "
                       "([analysis] correction = \"holm\"): each verdict uses the adjusted p."
                       if plan.get("correction") == "holm" else
                       "The primary tests are not corrected for their number ([analysis] correction "
                       "= \"none\"; declare correction = \"holm\" to correct across them)."))
              if plan["declared"] else
              (("The protocol declares no analysis plan ([analysis] table); the default below "
                if design.protocol is not None else
                "No protocol was given (no --protocol, no design.json beside the CSV), so no analysis "
                "plan was declared; the default below ")
               + f"({between.default_plan_words(st.get('layout'))}) is labelled "
               "primary for orientation only: it was not declared before the data were seen.")))
    lines = []
    for pp in plan["primary"]:
        t = next((t for t in st["tests"] if t["measure"] == pp["measure"] and t["test"] == pp["test"]
                  and t["role"] == "primary"), None)
        what = f"{pp['measure']} by {pp['test']} (alpha = {pp['alpha']:g})"
        why = f"; {pp['rationale']}" if pp["rationale"] else ""
        if t is None:
            lines.append(f"{what}: not analysed: the input has no values for this measure{why}")
        elif t["p_value"] is None:
            lines.append(f"{what}: not run ({t['note']}){why}")
        else:
            pj = t["details"].get("p_primary_adjusted", t["p_value"])
            verdict = "significant" if pj < pp["alpha"] else "not significant"
            lines.append(f"{what}: {t['apa']}, {verdict} at alpha = {pp['alpha']:g}{why}")
    b.append(("ul", lines))

    # -- preference
    if any(t["measure"] == "preference" for t in st["tests"]):
        b.append(("h2", "Preference"))
        counts = st["preference_counts"]
        b.append(("p", "Which condition the participant would choose for another task: " +
                  ", ".join(f"{design.cname(c)} {counts.get(c, 0)}" for c in order) +
                  f" (n = {sum(counts.values())})."))
        b.append(("ul", [_test_line(t) for t in st["tests"] if t["measure"] == "preference"]))

    # -- within-subject measures (NASA-TLX subscales together, after the overall score)
    subscales = [k for k in st["measures"] if k.startswith("tlx_") and k != "tlx_overall"]
    for key, label in st["measures"].items():
        if key in ("env_successes", "env_task_successes") or key in subscales:
            continue
        b.append(("h2", label))
        b.append(("table", _desc_table(st["descriptives"][key], order)))
        b.append(("ul", [_test_line(t) for t in _ordered(st, key)]))
        if key == "teaching_time_s" and any(v["locked"] for v in st.get("locked", {}).values()):
            lk = st["locked"]
            b.append(("p", "Runs that the teaching limit ended: " + ", ".join(
                f"{design.cname(c)} {lk[c]['locked']} of {lk[c]['n']}" for c in order if c in lk) +
                ". Their teaching time is the limit, not the time the teacher would have needed "
                "(right-censored): the means understate those conditions' times and the rank "
                "tests count them as ties at the limit. The Kaplan-Meier medians and the Cox "
                "model below treat them as censored."))
        if key == "teaching_time_s" and "survival" in st:
            b.append(("p", "Teaching time as censored data (Kaplan-Meier per condition; the limit "
                           "censors a run):"))
            b.append(("ul", survival.report_lines(st["survival"], design)))
            if _fig(files, "teaching_time_survival"):
                b.append(("img", _fig(files, "teaching_time_survival"),
                          "Kaplan-Meier: runs still teaching over time"))
        if "between" in st:
            b.extend(_by_level(st, key, order, design))
        name = "teaching_time" if key == "teaching_time_s" else key
        if _fig(files, name):
            b.append(("img", _fig(files, name), label))

    if subscales:
        b.append(("h2", "NASA-TLX subscales (raw, 0-100)"))
        rows = []
        for key in subscales:
            row = {"Subscale": key[4:]}
            for c in order:
                d = st["descriptives"][key].get(c, {})
                row[design.cname(c)] = (f"{_num(d.get('median'), 1)} [{_num(d.get('q1'), 1)}, "
                                        f"{_num(d.get('q3'), 1)}]")
            rows.append(row)
        b.append(("p", "Median [IQR] per condition; the tests of each subscale below (figures: "
                       "tlx_<subscale>.png)."))
        b.append(("table", pd.DataFrame(rows)))
        b.append(("ul", [_test_line(t) for k in subscales for t in _ordered(st, k)]))

    if st.get("instruments"):
        from analysis import instruments
        b.extend(instruments.report_blocks(st["instruments"], design))

    if st.get("reliability"):
        from analysis import reliability
        b.append(("h2", "Questionnaire reliability"))
        own = [k for k in st["reliability"] if k not in reliability.SCALES]
        b.append(("p", "Cronbach's α per condition from the item-level answers (tidy.csv: sus_1..sus_10, "
                       "tlx_*" + "".join(f", {k}'s items" for k in own) + "), SUS items scored in one "
                       "direction" + (", reverse-worded items of the protocol's own instruments reversed"
                                      if own else "") + "; 95 % CI by Feldt's method (pingouin)."))
        b.append(("ul", reliability.report_lines(st["reliability"], design)))

    # -- robustness
    b.append(("h2", "Constraint robustness"))
    if "robustness_totals" in st:
        def totals(tot: dict) -> str:
            return "; ".join(f"{tot[c]['mode']} {tot[c]['successes']}/{tot[c]['total']} "
                             f"({_num(tot[c]['percent'], 1)} %, Wilson 95 % CI "
                             f"{_num(tot[c]['ci95_percent'][0], 1)} to {_num(tot[c]['ci95_percent'][1], 1)} %)"
                             for c in order)

        b.append(("p", "Planning successes in the task's test environments"
                       + (" (the paper's measure)" if design.profile.name == "kurenkov2015" else "") + ". "
                       "Totals: " + totals(st["robustness_totals"]) + ". The Wilson intervals treat "
                       "every environment attempt as independent; attempts of one skill are not, so "
                       "they are narrower than the uncertainty about the condition (the per-skill "
                       "tests below take one value per participant)."))
        if "task_robustness_totals" in st:
            b.append(("p", "Task-valid successes (the skill plans and its planned execution does "
                           "the task): " + totals(st["task_robustness_totals"]) + "."))
        for key in ("env_successes", "env_task_successes"):
            if key in st["measures"]:
                b.append(("h3", st["measures"][key]))
                b.append(("table", _desc_table(st["descriptives"][key], order)))
                b.append(("ul", [_test_line(t) for t in _ordered(st, key)]))
                if "between" in st:
                    b.extend(_by_level(st, key, order, design))
        b.append(("h3", design.profile.table1_title))
        b.append(("table", t1))
        b.append(("h3", design.profile.table2_title))
        b.append(("table", t2))
        for cid, kg in (st.get("pre_vs_post") or {}).items():
            b.append(("h3", f"{kg['mode']} before vs after the GUI edits"))
            b.append(("p", f"Mean planning successes before the edits {_num(kg['pre_edit_mean'])} "
                           f"(SD {_num(kg['pre_edit_sd'])}), after {_num(kg['post_edit_mean'])} "
                           f"(SD {_num(kg['post_edit_sd'])}), n = {kg['n']}: {kg['improved']} improved, "
                           f"{kg['worse']} got worse, {kg['same']} unchanged."))
            b.append(("ul", [_test_line(t) for t in st["tests"] if t["measure"] == "env_successes_edit"
                             and kg["mode"] in t["name"]]))
        for name, title in (("robustness", "Planning successes per condition"),
                            ("robustness_task", "Task-valid successes per condition"),
                            ("robustness_by_skill", "Robustness per task and condition")):
            if _fig(files, name):
                b.append(("img", _fig(files, name), title))
    else:
        b.append(("p", "No robustness results (not evaluated, or no skills)."))
    b.extend(_orientation_blocks(data, order))

    b.extend(_condition_task_blocks(st))

    # -- order and carry-over
    b.append(("h2", "Order and carry-over (exploratory)"))
    cf = st["confound"]
    cells = "; ".join(f"{design.cname(c)}: " + ", ".join(f"{t} {n}" for t, n in row.items())
                      for c, row in cf["cells"].items())
    b.append(("p", "Condition x task cell counts (participants): " + cells + f" (cells of "
                   f"{cf['min_cell']} to {cf['max_cell']})." +
                   (" Every participant teaches the tasks in the same order, so task and position "
                    "are one factor: the condition effect is confounded with the task beyond what "
                    "the counterbalancing balances, and a position effect cannot be told from a "
                    "task effect." if cf["task_is_position"] else "")))
    for key, o in st["order"].items():
        mm = o["mixed_model"]
        lines = []
        if mm.get("subsample"):   # said first: every number below comes from the subsample
            lines.append(f"MixedLM {mm['subsample']}: the estimates, CIs, p values and Wald tests "
                         f"below are those of the subsample, not of all {mm['n_participants']:,} "
                         "participants (the fit is capped to keep it within seconds; the rank "
                         "tests and t tests above use everyone)")
        for label, model in (mm.get("models") or {}).items():
            if "coefficients" not in model:
                est = "; ".join(f"{k} {_num(v)}" for k, v in (model.get("estimates") or {}).items())
                lines.append(f"MixedLM {model.get('formula', label)}: {model.get('note', 'not fitted')}"
                             + (f" (estimates: {est})" if est else ""))
                continue
            co = "; ".join(f"{name.replace('C(condition)[T.', '').replace('C(position)[T.', 'position ').rstrip(']')} "
                           f"{_num(v['estimate'])} [{_num(v['ci95'][0])}, {_num(v['ci95'][1])}], "
                           f"{apa_p(v['p'])}" for name, v in model["coefficients"].items()
                           if name != "Intercept")
            wald = "; ".join(f"{term} χ²({w['df']}) = {_num(w['chi2'])}, {apa_p(w['p'])}"
                             for term, w in model["wald"].items())
            lines.append(f"MixedLM {model['formula']} (vs {design.cname(mm['reference'])}): {co}. "
                         f"Wald: {wald}" + (f" ({model['note']})" if model.get("note") else ""))
        if mm.get("note"):
            lines.append(mm["note"])
        pos = ", ".join(f"position {r['position']}: mean {_num(r['mean'], 1)} (n = {r['n']})"
                        for r in o["by_position"])
        lines.append(f"By position: {pos}")
        b.append(("h3", st["measures"].get(key, key)))
        b.append(("ul", lines))

    b.append(("h2", "All tests"))
    b.append(("table", _tests_table(st)))
    b.append(("p", "Methods. Friedman: scipy.stats.friedmanchisquare on complete cases (χ²F), Kendall's "
                   "W = χ²F / (n (k - 1)) with a percentile bootstrap CI (2000 resamples of "
                   "participants, fixed seed). Repeated-measures ANOVA: pingouin.rm_anova on "
                   "complete cases; Mauchly's test of sphericity; the Greenhouse-Geisser corrected "
                   "p is reported (Huynh-Feldt and uncorrected in the note); η²p (partial eta "
                   "squared) with a percentile bootstrap CI. W and η²p cannot be negative, so their "
                   "bootstrap intervals never contain 0: they describe the statistic's spread over "
                   "samples of this size and are not tests (the p value is). Pairs: Wilcoxon "
                   "signed-rank (scipy; T is the smaller signed-rank sum; zero differences dropped, "
                   "the n is the pairs used) with the Hodges-Lehmann estimate and its exact CI "
                   "(Walsh averages at the signed-rank critical value) and the matched-pairs "
                   "rank-biserial r (bootstrap CI); paired t with the mean difference and Cohen's d_z "
                   "(CI from the noncentral t); both Holm-corrected over the pairs of a measure. "
                   "Preference: χ² goodness of fit against equal counts with Cohen's w (CI by "
                   "inverting the noncentral χ², so it reaches 0 when the test is not significant), "
                   "and the exact multinomial test. Teaching time, censored at the limit: "
                   "Kaplan-Meier per condition (statsmodels SurvfuncRight; median with the "
                   "Brookmeyer-Crowley CI) and a Cox model stratified by participant (statsmodels "
                   "PHReg, Efron ties; likelihood-ratio test, hazard ratios of finishing with Wald "
                   "CIs); the mean-based tests of censored times are labelled. Robustness counts "
                   "(k of n environments): binomial GEE, logit link, exchangeable working "
                   "correlation within a participant, bias-reduced sandwich SEs (statsmodels), "
                   "Wald test and odds ratios; the pooled totals' Wilson intervals (statsmodels "
                   "proportion_confint) are descriptive. Order: statsmodels MixedLM with a "
                   "random intercept per participant (REML); a model that did not converge is "
                   "shown without p values. Descriptive CIs are t-based. "
                   "Bootstrap intervals are given only with at least 5 participants (pairs); a "
                   "Hodges-Lehmann interval that cannot reach 95 % with so few pairs (n < 6) "
                   "says the confidence it has. p values follow APA (p < .001, p > .999)."))
    if between.methods(st.get("layout")):
        b.append(("p", between.methods(st["layout"])))
    return b


def _orientation_blocks(data: StudyData, order: Sequence[str]) -> list:
    """Per condition, the c-keyframes with several orientations (issue 27), when the protocol
    learned with them or a skill has them."""
    from analysis.orientations import orientation_counts, sentence, shown

    design = data.design
    counts = orientation_counts(data.table, order)
    methods = {c.id: c.learn_method for c in design.conditions if c.learn_method and c.mode != "gui"}
    if not shown(counts, list(methods.values())):
        return []
    return [("h3", "Orientations per c-keyframe"),
            ("p", sentence(counts, {c: design.cname(c) for c in order}, methods))]


def _condition_task_sentence(ct: dict) -> str:
    how = {"crossed": "every condition teaches every task, the task order counterbalanced",
           "latin": "one task per condition, the tasks counterbalanced apart from the condition order"}
    what = ct.get("task_assignment", "by_position")
    return (f"Task is a factor of its own (tasks.assignment = \"{what}\""
            + (f": {how[what]}" if what in how else "") + f"): {ct['n_runs']} teaching runs, up to "
            f"{ct['runs_per_condition']} per participant and condition. The condition tests compare each "
            "participant's mean over a condition's tasks (successes and totals summed); the condition × task "
            "model of each measure is in the section \"Condition × task\".")


def _condition_task_blocks(st: dict) -> list:
    """The condition × task section: each measure's two-way RM ANOVA and mixed model, term by term."""
    if "condition_task" not in st:
        return []
    b: list[tuple] = [("h2", "Condition × task"),
                      ("p", "Each measure on the teaching runs (one value per participant, condition and task): "
                            "a two-way repeated-measures ANOVA (pingouin.rm_anova, participants with every "
                            "cell) and a linear mixed model y ~ condition * task with a random intercept per "
                            "participant (statsmodels MixedLM, REML; Wald tests). Roles as the analysis plan "
                            "gives them (a test the plan does not name is exploratory).")]
    for key, label in st["measures"].items():
        ts = [t for t in st["tests"] if t["measure"] == key and t["test"] in ("anova_rm2", "mixedlm_wald")]
        if not ts:
            continue
        b.append(("h3", f"{label}: condition × task"))
        b.append(("ul", [_test_line(t) for t in ts]))
    return b


def _ordered(st: dict, key: str) -> list[dict]:
    rank = {"primary": 0, "secondary": 1, "exploratory": 2}
    ts = [t for t in st["tests"] if t["measure"] == key and t["test"] not in ("anova_rm2", "mixedlm_wald")]
    return sorted(ts, key=lambda t: rank.get(t["role"], 3))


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


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "NA" if not math.isfinite(v) else f"{v:.1f}"
    if v is None or v is pd.NA:
        return "NA"
    return str(v)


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
            rows = "".join("<tr>" + "".join(f"<td>{html.escape(_cell(v))}</td>" for v in r) + "</tr>"
                           for r in df.itertuples(index=False))
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        elif kind == "img":
            data = base64.b64encode((out / blk[1]).read_bytes()).decode()
            stem = blk[1][:-4]
            also = [ext for ext in ("pdf", "svg") if (out / f"{stem}.{ext}").exists()]
            body.append(f'<figure><img alt="{html.escape(blk[2])}" src="data:image/png;base64,{data}">'
                        f"<figcaption>{html.escape(blk[2])} ({html.escape(blk[1])}"
                        + "".join(f", .{e}" for e in also)
                        + "; 7 in wide: " + html.escape(stem) + "_wide.*)</figcaption></figure>")
    style = ("body{font-family:system-ui,sans-serif;max-width:1000px;margin:2em auto;padding:0 1em;"
             "color:#222}table{border-collapse:collapse;margin:1em 0;font-size:0.9em}"
             "td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}th{background:#f3f3f3}"
             "img{max-width:600px;width:100%}code{background:#f3f3f3;padding:0 3px}")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<title>Analysis report</title>"
            f"<style>{style}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def terminal_summary(st: dict, problems: list[Problem], out: Path, design: Design) -> str:
    """The lines `study analyze` prints: participants and rows, exclusions, each primary test's APA
    result, the levels, preference counts, mean of each measure per condition, the problems (first 8)."""
    order = list(design.display_order)
    lines = [f"{st['n_participants']} participants, {st['n_rows']} participant x condition rows; "
             f"design from {design.source}"]
    if "exclusions" in st:
        ex = st["exclusions"]
        lines.append(f"excluded: {', '.join(e['participant'] for e in ex['excluded'])} (N {ex['n_before']} -> "
                     f"{ex['n_after']}; reasons in report.md)")
    for pp in st["plan"]["primary"]:
        t = next((t for t in st["tests"] if t["measure"] == pp["measure"] and t["test"] == pp["test"]
                  and t["role"] == "primary"), None)
        if t is not None and t["p_value"] is not None:
            lines.append(f"primary: {pp['measure']}: {t['apa']}")
    if "between" in st:
        lines.append(f"{st['between']['factor']}: " + ", ".join(f"{lv['name']} {lv['n']}"
                                                           for lv in st["between"]["levels"])
                     + (f", no level {st['between']['missing']}" if st["between"]["missing"] else ""))
    counts = st["preference_counts"]
    if counts and sum(counts.values()):
        lines.append("preference: " + ", ".join(f"{design.cname(c)} {counts.get(c, 0)}" for c in order))
    w = max([14] + [len(design.cname(c)) + 2 for c in order])  # whole names: two may share a prefix
    header = f"{'':24s}" + "".join(f"{design.cname(c):>{w}s}" for c in order)
    lines.append(header)
    for key, label in st["measures"].items():
        d = st["descriptives"].get(key)
        lines.append(f"{('mean ' + key)[:24]:24s}" + "".join(f"{_num(d[c]['mean'], 1):>{w}s}" for c in order))
    if "robustness_totals" in st:
        tot = st["robustness_totals"]
        lines.append(f"{'total planning successes':24s}" + "".join(
            f"{tot[c]['successes']}/{tot[c]['total']}".rjust(w) for c in order))
    if problems:
        lines.append(f"{len(problems)} data problem(s) (see report.md, 'Data problems'):")
        lines += [f"  - {p}" for p in problems[:8]]
        if len(problems) > 8:
            lines.append(f"  ... and {len(problems) - 8} more")
    lines.append(f"report: {out / 'report.html'} (also report.md, stats.json, tables as CSV and LaTeX)")
    return "\n".join(lines)
