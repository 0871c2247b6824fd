"""Live robustness feedback in the report (issue 13): the training score over the teaching time, the
box volumes, and beside them the robustness in the TEST scenes.

For a sessions folder whose recorded protocol has a condition with `feedback = "robustness"`,
`feedback_analysis(path, cache_dir)` folds every session with `study.log.SessionHistory` and returns:

  timeline   one row per /feedback result shown while teaching: participant, condition, task,
             teaching time (s, pauses excluded), n_ok / n_total (task-valid successes in the
             training scenes), the trigger, latency
  volumes    one row per skill snapshot while teaching, in every condition of a mode that has a
             feedback condition: teaching time, c-keyframes, total box volume (cm^3)
  finals     one row per participant x condition: final training score (feedback conditions),
             final box volume, and the final skill's successes in the task's 15 TEST scenes
             (planning and task-valid; ckf.robustness through analysis.robustness's cache, so the
             report's own evaluation is reused)

`blocks(fa)` gives the report's section; `write(fa, out)` the CSVs and the figure. The training
scenes are disjoint from the test scenes (ckf.environments), and the test-set numbers here never
read a /feedback record: feedback cannot leak into the measure. Paired comparisons of each
feedback condition with the no-feedback condition of the same mode are descriptive (mean paired
difference, t-based 95 % CI) and get a Wilcoxon signed-rank test only with at least 6 non-zero
paired differences; a pilot's handful of participants is said to be too few, not tested.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis import apa
from analysis.load import participant_folders

FIGURE = "feedback_training_score.png"


@dataclasses.dataclass
class FeedbackAnalysis:
    """The report's live-feedback section (module docstring): the protocol's conditions, the timeline,
    volumes and finals tables, the paired comparisons and the problems met."""

    conditions: list[dict]  # every condition of the protocol: id, name, mode, feedback
    timeline: pd.DataFrame
    volumes: pd.DataFrame
    finals: pd.DataFrame
    comparisons: list[dict]
    problems: list[str]

    @property
    def feedback_conditions(self) -> list[dict]:
        """The conditions whose protocol feedback is "robustness"."""
        return [c for c in self.conditions if c["feedback"] == "robustness"]


def skill_volume_cm3(skill: dict) -> float:
    """Total volume of a skill's c-keyframe boxes (Skill.to_dict()), cm^3 (overlaps counted twice)."""
    return float(sum(8.0 * np.prod(np.asarray(k.get("half_extents") or [0, 0, 0], float))
                     for k in skill.get("keyframes") or []) * 1e6)


def _protocol_conditions(protocol) -> list[dict]:
    return [{"id": c.id, "name": c.name, "mode": c.mode, "feedback": getattr(c, "feedback", "none") or "none"}
            for c in protocol.conditions]


def _start_says_no_feedback(folder: Path) -> bool:
    """Whether the session's start record (read alone, O(1) records) carries a protocol without a
    feedback condition; False when it cannot say (no start, unreadable): the full read decides."""
    from study.log import SessionHistory

    try:
        start = SessionHistory.read_ends(folder).start
    except Exception:  # noqa: BLE001 - the full read below reports it
        return False
    proto = getattr(start, "protocol", None)
    conds = proto.get("conditions") if isinstance(proto, dict) else None
    if not isinstance(conds, list):
        return False
    return not any(isinstance(c, dict) and c.get("feedback") == "robustness" for c in conds)


def feedback_analysis(path: str | Path, cache_dir: str | Path | None = None, *, table: pd.DataFrame | None = None,
                      n_jobs: int = 1, progress: bool = False, seed: int = 0,
                      evaluate: bool = True) -> FeedbackAnalysis | None:
    """The feedback section's data, or None when no session's protocol has a feedback condition.

    `table`: the report's participant x condition table; its test-set columns (env_successes,
    env_task_successes, env_total) are used where the final skill is the same, so nothing is
    evaluated twice; the rest is evaluated through analysis.robustness's cache (`cache_dir`)."""
    from study.log import SessionHistory
    from study.recorded import recorded_design

    path = Path(path)
    if not path.is_dir():
        return None
    folders, _ = participant_folders(path)
    conditions: list[dict] = []
    timeline, volumes, finals, problems = [], [], [], []
    final_skills: dict[tuple[str, str], dict] = {}
    for folder in folders:
        if _start_says_no_feedback(folder):
            continue       # read in full only the sessions whose protocol has a feedback condition
        try:
            h = SessionHistory.read(folder)
        except Exception as e:  # one unreadable log must not lose the others (the report lists it)
            problems.append(f"{folder.name}: log unreadable for the feedback section ({type(e).__name__}: {e})")
            continue
        protocol = recorded_design(h).protocol
        if protocol is None:
            continue
        conds = _protocol_conditions(protocol)
        if not any(c["feedback"] == "robustness" for c in conds):
            continue
        if not conditions:
            conditions = conds
        by_id = {c["id"]: c for c in conds}
        fb_modes = {c["mode"] for c in conds if c["feedback"] == "robustness"}
        pid = h.participant or folder.name
        for ch in h.conditions:
            info = by_id.get(ch.condition)
            if info is None or info["mode"] not in fb_modes:
                continue
            run = ch.teaching
            if not run.entered:
                continue
            base = {"participant": pid, "condition": ch.condition, "feedback": info["feedback"],
                    "mode": info["mode"], "task": run.task, "position": ch.position}
            shown = [f for f in run.feedback_results if f.phase in (None, "teaching")]
            for f in shown:
                timeline.append({**base, "teaching_time_s": run.teaching_time_at(f.t_mono), "n_ok": f.n_ok,
                                 "n_planned": f.n_planned, "n_total": f.n_total,
                                 "score": f.n_ok / f.n_total if f.n_total else math.nan, "trigger": f.trigger,
                                 "skill_hash": f.skill_hash, "latency_s": f.latency_s, "cached": f.cached})
            for s in run.skills:
                if s.reason == "final" or not isinstance(s.skill, dict):
                    continue
                volumes.append({**base, "teaching_time_s": run.teaching_time_at(s.t_mono), "reason": s.reason,
                                "keyframes": len(s.skill.get("keyframes") or []),
                                "volume_cm3": skill_volume_cm3(s.skill)})
            final = run.final_skill
            if final is None or not isinstance(final.skill, dict):
                continue
            final_skills[(pid, ch.condition)] = final.skill
            last = shown[-1] if shown else None
            finals.append({**base, "teaching_time_s": run.time_spent(), "evaluations": len(shown),
                           "looks": len(run.feedback_looks),
                           "final_training_ok": last.n_ok if last is not None else math.nan,
                           "final_training_total": last.n_total if last is not None else math.nan,
                           "final_training_current": (last.skill_hash == final.skill_hash) if last else None,
                           "first_training_ok": shown[0].n_ok if shown else math.nan,
                           "keyframes": len(final.skill.get("keyframes") or []),
                           "final_volume_cm3": skill_volume_cm3(final.skill),
                           "test_successes": math.nan, "test_task_successes": math.nan, "test_total": math.nan})
    if not conditions:
        return None
    fin = pd.DataFrame(finals)
    if len(fin) and table is not None:
        _from_table(fin, table, final_skills)
    todo = {k: v for k, v in final_skills.items()
            if len(fin) and fin[(fin["participant"] == k[0]) & (fin["condition"] == k[1])]["test_total"].isna().any()}
    if evaluate and todo:
        problems += _test_robustness(fin, todo, cache_dir, n_jobs=n_jobs, progress=progress, seed=seed)
    fa = FeedbackAnalysis(conditions, pd.DataFrame(timeline), pd.DataFrame(volumes), fin, [], problems)
    fa.comparisons = compare(fa)
    return fa


def _from_table(fin: pd.DataFrame, table: pd.DataFrame, skills: dict) -> None:
    """Copy the report's test-set figures for the same participant, condition and final skill."""
    need = {"participant", "condition", "env_successes", "env_total"}
    if not need <= set(table.columns):
        return
    for i, r in fin.iterrows():
        rows = table[(table["participant"].astype(str) == str(r["participant"]))
                     & (table["condition"].astype(str) == str(r["condition"]))]
        if len(rows) != 1 or pd.isna(rows["env_successes"].iloc[0]):
            continue
        row = rows.iloc[0]
        if "skill_hash" in table.columns and isinstance(row["skill_hash"], str):
            from ckf.skill import Skill
            try:
                if Skill.from_dict(skills[(r["participant"], r["condition"])]).content_hash() != row["skill_hash"]:
                    continue
            except Exception:
                continue
        fin.at[i, "test_successes"] = float(row["env_successes"])
        ts = row.get("env_task_successes") if "env_task_successes" in table.columns else math.nan
        fin.at[i, "test_task_successes"] = float(ts) if ts is not None and not pd.isna(ts) else math.nan
        fin.at[i, "test_total"] = float(row["env_total"])


def _test_robustness(fin: pd.DataFrame, skills: dict, cache_dir, *, n_jobs: int, progress: bool,
                     seed: int) -> list[str]:
    """Fill the test-set columns of `fin` in place (the 15 TEST scenes, the report's cache)."""
    from analysis.robustness import evaluate_skills
    from ckf.skill import Skill

    loaded: dict[tuple[str, str], Skill] = {}
    problems = []
    for key, d in skills.items():
        try:
            loaded[key] = Skill.from_dict(d)
        except Exception as e:
            problems.append(f"{key[0]} / {key[1]}: final skill unreadable ({type(e).__name__}: {e})")
    try:
        results, _, _ = evaluate_skills(list(loaded.values()), cache_dir, n_jobs=n_jobs, progress=progress, seed=seed)
    except Exception as e:  # noqa: BLE001 - the rest of the section stands without it
        return problems + [f"test-set robustness not evaluated for the feedback section ({type(e).__name__}: {e})"]
    for i, r in fin.iterrows():
        s = loaded.get((r["participant"], r["condition"]))
        res = results.get(s.content_hash()) if s is not None else None
        if res is None:
            continue
        fin.at[i, "test_successes"] = res.get("successes", math.nan)
        fin.at[i, "test_task_successes"] = _task_successes(res)
        fin.at[i, "test_total"] = res.get("total", math.nan)
    return problems


def _task_successes(res: dict) -> float:
    """Task-valid successes (C3) of a cached result: its `task_successes`, else counted from its
    per-environment rows; NA when any environment was not checked (an older result), never 0."""
    ts = res.get("task_successes")
    if ts is not None:
        return float(ts)
    rows = res.get("environments") or res.get("results") or []
    done = [r.get("task_done") for r in rows]
    if not done or any(d is None for d in done):
        return math.nan
    return float(sum(bool(d) for d in done))


def _paired(a: pd.Series, b: pd.Series) -> dict:
    d = (a - b).dropna()
    n = int(len(d))
    out: dict[str, Any] = {"n": n, "mean_difference": float(d.mean()) if n else math.nan,
                           "ci95": [math.nan, math.nan], "test": None}
    if n >= 2:
        from scipy import stats as ss
        half = float(ss.t.ppf(0.975, n - 1) * d.std(ddof=1) / math.sqrt(n))
        out["ci95"] = [out["mean_difference"] - half, out["mean_difference"] + half]
    nonzero = int((d != 0).sum())
    if nonzero >= 6:
        from scipy import stats as ss
        w = ss.wilcoxon(d, zero_method="wilcox")
        out["test"] = {"name": "Wilcoxon signed-rank (scipy.stats.wilcoxon, zero differences dropped)",
                       "statistic": float(w.statistic), "p": float(w.pvalue), "n_nonzero": nonzero}
    else:
        out["test"] = {"name": "none", "why": f"{nonzero} non-zero paired difference(s): too few for a test "
                                              "(at least 6)"}
    return out


def compare(fa: FeedbackAnalysis) -> list[dict]:
    """Each feedback condition against the no-feedback condition of its mode, paired by participant."""
    fin = fa.finals
    out = []
    if not len(fin):
        return out
    for c in fa.feedback_conditions:
        base = [o for o in fa.conditions if o["mode"] == c["mode"] and o["feedback"] != "robustness"]
        if not base:
            continue
        b = base[0]
        with_fb = fin[fin["condition"] == c["id"]].set_index("participant")
        without = fin[fin["condition"] == b["id"]].set_index("participant")
        row = {"feedback": c["id"], "baseline": b["id"]}
        for col in ("test_task_successes", "test_successes", "final_volume_cm3"):
            row[col] = _paired(with_fb[col].astype(float), without[col].astype(float).reindex(with_fb.index))
        out.append(row)
    return out


def summary_table(fa: FeedbackAnalysis) -> pd.DataFrame:
    """Per condition: participants, evaluations, training score first -> final, volume, test successes."""
    fin = fa.finals
    rows = []
    for c in fa.conditions:
        f = fin[fin["condition"] == c["id"]] if len(fin) else fin
        if not len(f):
            continue
        fb = c["feedback"] == "robustness"

        def m(col: str, digits: int = 1) -> str:
            v = f[col].astype(float).dropna()
            if not len(v):
                return "NA"
            return f"{v.mean():.{digits}f} (SD {v.std(ddof=1):.{digits}f})" if len(v) > 1 else f"{v.mean():.{digits}f}"

        rows.append({"condition": f"{c['name']} ({c['id']})", "feedback": "yes" if fb else "no", "n": len(f),
                     "evaluations shown": m("evaluations", 1) if fb else "-",
                     "first training score shown": m("first_training_ok") if fb else "-",
                     "final training score": m("final_training_ok") if fb else "-",
                     "final box volume cm^3": m("final_volume_cm3", 0),
                     "test: plans (of 15)": m("test_successes"),
                     "test: does the task (of 15)": m("test_task_successes")})
    return pd.DataFrame(rows)


def write(fa: FeedbackAnalysis, out: Path, formats: tuple[str, ...] = ("png", "pdf", "svg")) -> dict[str, Path]:
    """feedback_timeline.csv, feedback_volumes.csv, feedback_finals.csv and the figure (PNG, PDF, SVG)."""
    out = Path(out)
    files = {}
    for name, df in (("feedback_timeline.csv", fa.timeline), ("feedback_volumes.csv", fa.volumes),
                     ("feedback_finals.csv", fa.finals)):
        files[name] = out / name
        df.to_csv(files[name], index=False)
    for p in figure(fa, out, formats):
        files[p.name] = p
    return files


def _volume_axis(ax, values) -> None:
    """Box volume spans orders of magnitude: a log axis with 1-2-5 ticks labelled, else linear."""
    from matplotlib.ticker import FuncFormatter, LogLocator

    v = np.asarray([x for x in values if np.isfinite(x) and x > 0], float)
    if len(v) and v.max() / v.min() > 50:
        ax.set_yscale("log")
        ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{y:g}"))
        ax.yaxis.set_minor_formatter(FuncFormatter(lambda y, _: ""))
    else:
        ax.set_ylim(bottom=0)


def figure(fa: FeedbackAnalysis, out: Path, formats: tuple[str, ...] = ("png", "pdf", "svg")) -> list[Path]:
    """Per feedback condition: every participant's training score over the teaching time (one
    colour per participant, the same in both panels' legend) and the box volume with and without
    feedback. 7 in wide per feedback condition, 8 pt text, checked for legibility on saving."""
    if not len(fa.timeline) and not len(fa.volumes):
        return []
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis import figures as fg

    fbc = fa.feedback_conditions
    people = sorted(set(fa.timeline["participant"].astype(str)) if len(fa.timeline) else set())
    pcol = fg.participant_colors(people)
    with plt.rc_context(fg.RC):
        fig, axes = plt.subplots(2, max(1, len(fbc)), figsize=(7.0 * max(1, len(fbc)), 6.0), squeeze=False,
                                 layout="constrained")
        for j, c in enumerate(fbc):
            ax = axes[0][j]
            tl = fa.timeline[fa.timeline["condition"] == c["id"]] if len(fa.timeline) else fa.timeline
            for pid, g in (tl.groupby("participant") if len(tl) else []):
                ax.step(g["teaching_time_s"], g["n_ok"], where="post", label=str(pid), color=pcol[str(pid)],
                        lw=1.0, alpha=0.9)
            total = int(tl["n_total"].max()) if len(tl) else 15
            ax.set_ylim(-0.5, total + 0.5)
            ax.set_xlim(left=0)
            ax.set_title(f"{c['name']}: training score while teaching")
            ax.set_xlabel("Teaching time (s)")
            ax.set_ylabel(f"Practice scenes that work (of {total})")
            ax.grid(alpha=0.3, lw=0.5)
            if len(tl):
                n = tl["participant"].nunique()
                ax.legend(fontsize=6, ncol=max(1, min(6, (n + 5) // 6)), loc="center left",
                          bbox_to_anchor=(1.01, 0.5), frameon=False, title="participant", title_fontsize=6)
            ax = axes[1][j]
            vol = fa.volumes[fa.volumes["mode"] == c["mode"]] if len(fa.volumes) else fa.volumes
            for (pid, cid), g in (vol.groupby(["participant", "condition"]) if len(vol) else []):
                fb = cid == c["id"]
                ax.step(g["teaching_time_s"], g["volume_cm3"], where="post",
                        color="#DD8452" if fb else "0.6", alpha=0.85, lw=0.9)
            ax.plot([], [], color="#DD8452", label=f"{c['name']} (feedback)")
            ax.plot([], [], color="0.6", label="same mode, no feedback")
            _volume_axis(ax, vol["volume_cm3"] if len(vol) else [])
            ax.set_xlim(left=0)
            ax.set_title(f"{c['name']}: box volume while teaching")
            ax.set_xlabel("Teaching time (s)")
            ax.set_ylabel("Total c-keyframe box volume (cm³)")
            ax.grid(alpha=0.3, lw=0.5, which="major")
            ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
        return fg._save(fig, Path(out), FIGURE[:-4], tuple(formats))


def _fmt(x: float, digits: int = 2) -> str:
    return "NA" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def blocks(fa: FeedbackAnalysis, files: dict) -> list[tuple]:
    """The report's "Live robustness feedback" section (report.py block tuples)."""
    b: list[tuple] = [("h2", "Live robustness feedback")]
    names = ", ".join(f"{c['name']} ({c['id']})" for c in fa.feedback_conditions)
    n_p = fa.finals["participant"].nunique() if len(fa.finals) else 0
    b.append(("p", f"Conditions with feedback: {names}; {n_p} participants. After each edit or finished "
                   "demonstration the page showed in how many of the task's 15 TRAINING scenes the skill plans "
                   "and does the task. The test columns are the final skills in the 15 TEST scenes (disjoint "
                   "from the training scenes; no feedback record is read for them). Means (SD) over "
                   "participants; the training score is the last one shown. Each participant taught each "
                   "condition on a different task (the protocol's counterbalancing spreads tasks over "
                   "conditions), so condition means mix tasks."))
    tab = summary_table(fa)
    if len(tab):
        b.append(("table", tab))
    if len(fa.timeline):
        lat = fa.timeline["latency_s"].astype(float).dropna()
        per = fa.timeline.groupby(["participant", "condition"])["n_ok"]
        rose = int((per.last() > per.first()).sum())
        b.append(("p", f"{len(fa.timeline)} evaluations shown; the training score rose from the first to the last "
                       f"shown in {rose} of {per.ngroups} participant x condition runs. Latency from the skill "
                       f"change to the meter: median {_fmt(float(lat.median()) if len(lat) else math.nan, 3)} s "
                       "(session clock; 0 in simulated sessions)."))
    lines = []
    for cmp in fa.comparisons:
        for col, what in (("test_task_successes", "test scenes where the final skill does the task"),
                          ("test_successes", "test scenes where it plans"),
                          ("final_volume_cm3", "final box volume (cm^3)")):
            r = cmp[col]
            t = r["test"] or {}
            test = (f"{t['name']}: T = {_fmt(t['statistic'], 1)}, {apa.p(t['p'])}, n = {t['n_nonzero']}"
                    if t.get("p") is not None else f"no test: {t.get('why', '')}")
            lines.append(f"{cmp['feedback']} - {cmp['baseline']}, {what}: mean paired difference "
                         f"{_fmt(r['mean_difference'])} (95 % CI {_fmt(r['ci95'][0])} to {_fmt(r['ci95'][1])}, "
                         f"n = {r['n']}); {test}")
    if lines:
        b.append(("h3", "With vs without feedback (same mode, paired by participant)"))
        b.append(("ul", lines))
    if FIGURE in files:
        b.append(("img", FIGURE, "Training score and box volume over the teaching time"))
    if fa.problems:
        b.append(("ul", fa.problems))
    return b


def report_section(path: str | Path, out: Path, *, table: pd.DataFrame | None = None, cache_dir=None,
                   n_jobs: int = 1, progress: bool = False, seed: int = 0,
                   robustness: bool = True) -> tuple[list[tuple], dict[str, Path]]:
    """The hook report.py calls: ([], {}) when the sessions have no feedback condition."""
    fa = feedback_analysis(path, cache_dir, table=table, n_jobs=n_jobs, progress=progress, seed=seed,
                           evaluate=robustness)
    if fa is None:
        return [], {}
    files = write(fa, out)
    return blocks(fa, files), files
