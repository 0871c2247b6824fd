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

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable, Sequence

import pandas as pd

from analysis import condition_task, figures, stats, survival, tables
from analysis.design import Design
from analysis.load import AnalysisInputError, Problem, StudyData, load, session_segments
from analysis.report_blocks import report_blocks
from analysis.report_render import html_page, markdown, terminal_summary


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
        blocks = report_blocks(data, st, tables.table1(cells, design),
                         tables.table2(table, design, with_counts=True), files) + fb_blocks
        blocks += execution.blocks(st["execution"], design)
        files["report.md"] = out / "report.md"
        files["report.md"].write_text(markdown(blocks))
        files["report.html"] = out / "report.html"
        files["report.html"].write_text(html_page(blocks, out))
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
