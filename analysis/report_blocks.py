"""The report's content as blocks (headings, paragraphs, lists, tables, figures): what report.md and
report.html say, in the order a reader needs it (primary results first), each number formatted once."""

from __future__ import annotations

import math
from typing import Any, Sequence

import pandas as pd

from analysis import between, survival
from analysis import apa
from analysis.apa import p as apa_p
from analysis.design import Design
from analysis.load import Problem, StudyData

#: how many problems of one kind report.md lists (stats.json has them all)
REPORT_PROBLEMS_PER_KIND = 40


def fmt_num(x: Any, digits: int = 2) -> str:
    """A number as the report prints it: NA for none or non-finite, small values in 2 significant digits."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "NA"
    if isinstance(x, list):
        return "[" + ", ".join(fmt_num(v, digits) for v in x) + "]"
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
            row[design.cname(c)] = (f"{fmt_num(cell.get('mean'), 1)} ({fmt_num(cell.get('sd'), 1)}), "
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
        rows.append({"Condition": d["mode"], "n": d["n"], "Mean": fmt_num(d["mean"], digits),
                     "SD": fmt_num(d["sd"], digits),
                     "95 % CI of mean": f"{fmt_num(d['ci95'][0], digits)} to {fmt_num(d['ci95'][1], digits)}",
                     "Median": fmt_num(d["median"], digits),
                     "IQR": f"{fmt_num(d['q1'], digits)} to {fmt_num(d['q3'], digits)}"})
    return pd.DataFrame(rows)


def _tests_table(st: dict) -> pd.DataFrame:
    rows = []
    for t in st["tests"]:
        df = t["df"]
        rows.append({"Role": t["role"], "Test": t["name"], "Statistic": fmt_num(t["statistic"]),
                     "df": (", ".join(fmt_num(d, 2) for d in df) if isinstance(df, list)
                            else (fmt_num(df, 0) if df is not None else "")),
                     "p": _bare_p(t["p_value"]),
                     "p (Holm)": _bare_p(t["p_adjusted"]) if t["p_adjusted"] is not None else "",
                     "Effect size": (f"{t['effect_size_name']} = {fmt_num(t['effect_size'])}"
                                     + (f" {fmt_num(t['ci95'])}" if t["ci95"] else "")
                                     if t["effect_size"] is not None else ""),
                     "Estimate": (f"{fmt_num(t['estimate'])} {fmt_num(t['estimate_ci'])}"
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


def report_blocks(data: StudyData, st: dict, t1: pd.DataFrame, t2: pd.DataFrame, files: dict) -> list:
    """The report as blocks (`("h2", text)`, `("p", text)`, `("ul", items)`, `("table", frame)`,
    `("img", file, caption)`) from the statistics `st`, Tables I and II and the figure `files`."""
    design = data.design
    order = list(design.display_order)
    b: list[tuple] = []
    b.append(("h1", f"{design.name or 'Study'}: analysis report"))
    b.append(("p", f"Source: `{st['source']}` ({data.kind}); {st['n_participants']} participants, "
                   f"{st['n_rows']} participant x condition rows. Design from {design.source}: "
                   f"conditions {', '.join(f'{c.name} ({c.id})' for c in design.conditions)}; tasks "
                   f"{', '.join(design.tasks)}; teaching limit "
                   f"{fmt_num(design.teaching_limit_s, 0) + ' s' if design.teaching_limit_s else 'not known'}; "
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
                row[design.cname(c)] = (f"{fmt_num(d.get('median'), 1)} [{fmt_num(d.get('q1'), 1)}, "
                                        f"{fmt_num(d.get('q3'), 1)}]")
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
                             f"({fmt_num(tot[c]['percent'], 1)} %, Wilson 95 % CI "
                             f"{fmt_num(tot[c]['ci95_percent'][0], 1)} to {fmt_num(tot[c]['ci95_percent'][1], 1)} %)"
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
            b.append(("p", f"Mean planning successes before the edits {fmt_num(kg['pre_edit_mean'])} "
                           f"(SD {fmt_num(kg['pre_edit_sd'])}), after {fmt_num(kg['post_edit_mean'])} "
                           f"(SD {fmt_num(kg['post_edit_sd'])}), n = {kg['n']}: {kg['improved']} improved, "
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
                est = "; ".join(f"{k} {fmt_num(v)}" for k, v in (model.get("estimates") or {}).items())
                lines.append(f"MixedLM {model.get('formula', label)}: {model.get('note', 'not fitted')}"
                             + (f" (estimates: {est})" if est else ""))
                continue
            co = "; ".join(f"{name.replace('C(condition)[T.', '').replace('C(position)[T.', 'position ').rstrip(']')} "
                           f"{fmt_num(v['estimate'])} [{fmt_num(v['ci95'][0])}, {fmt_num(v['ci95'][1])}], "
                           f"{apa_p(v['p'])}" for name, v in model["coefficients"].items()
                           if name != "Intercept")
            wald = "; ".join(f"{term} χ²({w['df']}) = {fmt_num(w['chi2'])}, {apa_p(w['p'])}"
                             for term, w in model["wald"].items())
            lines.append(f"MixedLM {model['formula']} (vs {design.cname(mm['reference'])}): {co}. "
                         f"Wald: {wald}" + (f" ({model['note']})" if model.get("note") else ""))
        if mm.get("note"):
            lines.append(mm["note"])
        pos = ", ".join(f"position {r['position']}: mean {fmt_num(r['mean'], 1)} (n = {r['n']})"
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
    methods = {c.id: c.learn_method for c in design.conditions if c.learn_method and design.mode_has(c.id, "demonstrates")}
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
