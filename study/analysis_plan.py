"""The declared analysis plan: a protocol's `[analysis]` table, parsed and validated.

A study names, before it runs, each measure's primary test and the alpha it is judged at; the
report then puts those results first and labels every other test secondary (another test of a
planned measure) or exploratory (a measure the plan does not name). Example::

    [analysis]
    alpha = 0.05

    [analysis.primary]             # measure = test
    preference = "chisquare"
    teaching_time_s = "friedman"

    [analysis.rationale]           # measure = why this test (printed in the report)
    teaching_time_s = "our choice: the paper describes teaching time without a test"

    [analysis.measures]            # optional: a measure's own alpha
    preference = { alpha = 0.01 }

`task_measure` names which verdict task success (`env_task_successes`) is: "physics" (each plan
executed in the task's physical world, ckf.world) or "kinematic" (the fast check of the planned
poses, ckf.task_check; a protocol that does not name it, as every protocol recorded before
issue 21); the report gives their agreement when physics ran. `pour_fraction` (a number above 0,
at most 1; e.g. 0.7) is the physics verdict's pour rule: at least that fraction of the cup's
contents must end in the bowl; a protocol that does not give it is judged by the task data's
(`ckf.tasks.PourGoal.fraction`, 0.7). `study evaluate --protocol`, the preview and the report
all read it from the protocol.

A protocol without `[analysis]` gets `AnalysisPlan.default(...)`: Friedman (3+ conditions) or
Wilcoxon (2) for every measure and chi-square for the preference, labelled as the default and
not a declaration. In a between-subjects study (each `[[between.levels]]` gets one condition)
the conditions are independent groups: the default is Mann-Whitney U (2 groups) or
Kruskal-Wallis (3+), and the plan may name those, Welch's t or Welch's ANOVA, but no
within-subject test. A mixed design's plan may name `mixed_anova` (condition x factor).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable

#: test name -> (what it is, the numbers of conditions it applies to)
TESTS: dict[str, tuple[str, tuple[int, int]]] = {
    "friedman": ("Friedman test (rank-based, within subjects)", (2, 99)),
    "anova_rm": ("repeated-measures ANOVA, Greenhouse-Geisser corrected", (2, 99)),
    "wilcoxon": ("Wilcoxon signed-rank test", (2, 2)),
    "ttest": ("paired t test", (2, 2)),
    "chisquare": ("chi-square goodness of fit against equal preference", (2, 99)),
    "exact_multinomial": ("exact multinomial test against equal preference", (2, 99)),
    "cox": ("Cox proportional hazards, stratified by participant (right-censored times)", (2, 99)),
    "gee_binomial": ("binomial GEE, exchangeable within participant (k-of-n counts)", (2, 99)),
    "mannwhitney": ("Mann-Whitney U test (independent groups)", (2, 2)),
    "welch_t": ("Welch's t test (independent groups)", (2, 2)),
    "kruskal": ("Kruskal-Wallis test (independent groups)", (2, 99)),
    "welch_anova": ("Welch's one-way ANOVA (independent groups)", (2, 99)),
    "mixed_anova": ("mixed ANOVA, condition (within) x the between-subjects factor", (2, 99)),
}

#: tests that fit only some measures: censored times (the limit ends a run) and k-of-n counts
TIME_TESTS = ("cox",)
TIME_MEASURES = ("teaching_time_s",)
COUNT_TESTS = ("gee_binomial",)
COUNT_MEASURES = ("env_successes", "env_task_successes")

#: the verdicts task success may be (`[analysis] task_measure`; ckf.robustness.MEASURES)
TASK_MEASURES = ("physics", "kinematic")

#: `[analysis] correction`: across the primary tests of the plan
CORRECTIONS = ("none", "holm")

#: which tests fit which kind of measure
CATEGORICAL_TESTS = ("chisquare", "exact_multinomial")
WITHIN_TESTS = ("friedman", "anova_rm", "wilcoxon", "ttest", "cox", "gee_binomial", "mixed_anova")
INDEPENDENT_TESTS = ("mannwhitney", "welch_t", "kruskal", "welch_anova")

#: measures every study has, and the ones an instrument adds (instrument -> measures)
BASE_MEASURES = ("teaching_time_s", "env_successes", "env_task_successes", "n_demonstrations",
                 "n_keyframes", "n_gui_edits")
INSTRUMENT_MEASURES = {
    "difficulty": ("difficulty",),
    "nasa_tlx": ("tlx_overall", "tlx_mental", "tlx_physical", "tlx_temporal", "tlx_performance",
                 "tlx_effort", "tlx_frustration"),
    "sus": ("sus_score",),
    "preference": ("preference",),
}


@dataclasses.dataclass(frozen=True)
class PlannedTest:
    """One primary test of the analysis plan: the measure, the test (e.g. "friedman"), its alpha, why."""

    measure: str
    test: str
    alpha: float
    rationale: str = ""


@dataclasses.dataclass(frozen=True)
class AnalysisPlan:
    """Each planned measure's primary test and alpha; `declared` is False for the default."""

    primary: tuple[PlannedTest, ...]
    alpha: float = 0.05
    declared: bool = True
    between: str | None = None       # a between-subjects factor (a column of the data)
    profile: str | None = None       # a presentation profile (e.g. "kurenkov2015")
    correction: str = "none"         # across the primary tests: "none" | "holm"
    task_measure: str = "kinematic"  # which verdict task success is (TASK_MEASURES); unnamed: as before issue 21
    #: the physics verdict's pour rule: the fraction of the cup's contents that must end in the
    #: bowl (`[analysis] pour_fraction`); None: the task data's (ckf.tasks.PourGoal.fraction)
    pour_fraction: float | None = None

    @property
    def goal_params(self) -> dict:
        """The goal parameters the physics measure is judged with (ckf.goals.GOAL_PARAMS)."""
        return {} if self.pour_fraction is None else {"pour_fraction": float(self.pour_fraction)}

    def for_measure(self, measure: str) -> PlannedTest | None:
        """The planned primary test of `measure`, or None when the plan has none for it."""
        return next((p for p in self.primary if p.measure == measure), None)

    def role(self, measure: str, test: str) -> str:
        """'primary', 'secondary' (another test of a planned measure) or 'exploratory'."""
        p = self.for_measure(measure)
        if p is None:
            return "exploratory"
        return "primary" if p.test == test else "secondary"

    def alpha_for(self, measure: str) -> float:
        """The alpha of `measure`'s planned test, else the plan's alpha."""
        p = self.for_measure(measure)
        return p.alpha if p else self.alpha

    @classmethod
    def default(cls, n_conditions: int, measures: Iterable[str], groups: int | None = None,
                why: str = "default plan (the protocol declares no [analysis] table)") -> "AnalysisPlan":
        """`groups`: the number of independent groups of a between-subjects study (else None);
        `why`: each test's rationale (a design read off a CSV has no protocol to declare one)."""
        if groups is not None:
            within = "kruskal" if groups >= 3 else "mannwhitney"
        else:
            within = "friedman" if n_conditions >= 3 else "wilcoxon"
        prim = tuple(PlannedTest(m, "chisquare" if m == "preference" else within, 0.05, why)
                     for m in measures)
        return cls(prim, 0.05, declared=False)

    @classmethod
    def from_protocol(cls, raw: dict | None, n_conditions: int,
                      measures: Iterable[str] = (), groups: int | None = None) -> "AnalysisPlan":
        """The plan a (valid) protocol dict declares, or the default when it has none."""
        table = (raw or {}).get("analysis") if isinstance(raw, dict) else None
        if not isinstance(table, dict) or not table.get("primary"):
            plan = cls.default(n_conditions, measures, groups)
            if isinstance(table, dict):
                plan = dataclasses.replace(plan, between=table.get("between"),
                                           profile=table.get("profile"),
                                           correction=str(table.get("correction", "none")),
                                           task_measure=str(table.get("task_measure", "kinematic")),
                                           pour_fraction=_fraction(table))
            return plan
        alpha = float(table.get("alpha", 0.05))
        own = table.get("measures") or {}
        why = table.get("rationale") or {}
        prim = tuple(PlannedTest(str(m), str(t), float((own.get(m) or {}).get("alpha", alpha)),
                                 str(why.get(m, ""))) for m, t in table["primary"].items())
        return cls(prim, alpha, True, table.get("between"), table.get("profile"),
                   str(table.get("correction", "none")), str(table.get("task_measure", "kinematic")),
                   _fraction(table))


def _fraction(table: dict) -> float | None:
    v = table.get("pour_fraction")
    return None if v is None else float(v)


def goal_params(raw: dict | None) -> dict:
    """The goal parameters a (valid) protocol dict's `[analysis]` sets ({} when none)."""
    table = (raw or {}).get("analysis") if isinstance(raw, dict) else None
    if not isinstance(table, dict) or table.get("pour_fraction") is None:
        return {}
    return {"pour_fraction": float(table["pour_fraction"])}


def known_measures(instruments: Iterable[str]) -> tuple[str, ...]:
    """The measures a plan may name: the base measures plus those of these instruments."""
    out = list(BASE_MEASURES)
    for name in instruments:
        out += INSTRUMENT_MEASURES.get(name, ())
    return tuple(out)


def _toml_kind(v: Any) -> str:
    return {dict: "table", list: "list", bool: "boolean", int: "number", float: "number"}.get(type(v), type(v).__name__)


def problems(table: Any, n_conditions: int, instruments: Iterable[str], kind: str = "within",
             groups: int | None = None, own_measures: Iterable[str] = ()) -> list[tuple[tuple, str]]:
    """[(field path, message)] for an `[analysis]` table; [] when it is valid or absent.
    `kind`: the protocol's design ("within", "mixed", "between"); `groups`: the independent groups
    of a between-subjects design (its conditions); `own_measures`: the scores of the protocol's own
    Likert instruments asked after each condition (each one a measure named by its id)."""
    if table is None:
        return []
    out: list[tuple[tuple, str]] = []
    base = ("analysis",)
    if not isinstance(table, dict):
        return [(base, f"expected a table, got {type(table).__name__}")]
    allowed = ("alpha", "primary", "rationale", "measures", "between", "profile", "correction", "task_measure",
               "pour_fraction")
    for k in table:
        if k not in allowed:
            out.append((base + (k,), f"unknown field (known: {', '.join(allowed)})"))

    def check_alpha(v: Any, path: tuple) -> None:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or not 0 < v < 1:
            out.append((path, f"alpha must be a number between 0 and 1 (e.g. 0.05), got {v!r}"))

    if "alpha" in table:
        check_alpha(table["alpha"], base + ("alpha",))
    measures = known_measures(instruments) + tuple(own_measures)
    prim = table.get("primary", {})
    if not isinstance(prim, dict):
        out.append((base + ("primary",), "expected a table of measure = \"test\""))
        prim = {}
    for m, t in prim.items():
        path = base + ("primary", m)
        if m not in measures:
            out.append((path, f"unknown measure {m!r} for this protocol's instruments; known: "
                              f"{', '.join(measures)}"))
            continue
        if not isinstance(t, str):  # a list or table here would be unhashable below
            out.append((path, f"expected a test name in quotes (e.g. \"friedman\"), got a "
                              f"{_toml_kind(t)}; use one of {', '.join(TESTS)}"))
            continue
        if t not in TESTS:
            out.append((path, f"unknown test {t!r}; use one of {', '.join(TESTS)}"))
            continue
        lo, hi = TESTS[t][1]
        if (m == "preference") != (t in CATEGORICAL_TESTS):
            want = CATEGORICAL_TESTS if m == "preference" else (
                INDEPENDENT_TESTS if kind == "between" else WITHIN_TESTS)
            out.append((path, f"{t} does not test {m}; use one of {', '.join(want)}"))
        elif t in TIME_TESTS and m not in TIME_MEASURES:
            out.append((path, f"{t} models right-censored times; it applies to "
                              f"{', '.join(TIME_MEASURES)}, not {m}"))
        elif t in COUNT_TESTS and m not in COUNT_MEASURES:
            out.append((path, f"{t} models k-of-n counts; it applies to "
                              f"{', '.join(COUNT_MEASURES)}, not {m}"))
        elif t in INDEPENDENT_TESTS and kind != "between":
            out.append((path, f"{t} compares independent groups, but every participant here teaches "
                              f"{'two or more' if kind == 'mixed' else 'every'} condition(s). Fix: use one of "
                              f"{', '.join(WITHIN_TESTS if kind == 'mixed' else WITHIN_TESTS[:4])}"))
        elif m != "preference" and t not in INDEPENDENT_TESTS and kind == "between":
            alt = "mannwhitney or welch_t" if (groups or n_conditions) == 2 else "kruskal or welch_anova"
            out.append((path, f"{t} is a within-subjects test, but each participant here teaches one "
                              f"condition ([[between.levels]] conditions): the conditions are independent "
                              f"groups. Fix: use {alt}"))
        elif t == "mixed_anova" and kind != "mixed":
            out.append((path, "mixed_anova needs a between-subjects factor ([between]) whose participants "
                              "teach two or more conditions. Fix: use friedman or anova_rm (wilcoxon or ttest "
                              "for 2 conditions)"))
        elif not lo <= (groups if kind == "between" and groups else n_conditions) <= hi:
            k = groups if kind == "between" and groups else n_conditions
            if kind == "between":
                alt = "mannwhitney or welch_t" if k == 2 else "kruskal or welch_anova"
            else:
                alt = "wilcoxon or ttest" if k == 2 else "friedman or anova_rm"
            out.append((path, f"{t} does not apply to {k} {'groups' if kind == 'between' else 'conditions'}; "
                              f"use {alt}"))
    for key in ("rationale", "measures"):
        sub = table.get(key, {})
        if not isinstance(sub, dict):
            out.append((base + (key,), "expected a table keyed by measure"))
            continue
        for m, v in sub.items():
            if m not in prim:
                out.append((base + (key, m), f"{m!r} is not in [analysis.primary]. Fix: name the "
                                             "measure as in [analysis.primary]"))
            elif key == "rationale" and not isinstance(v, str):
                out.append((base + (key, m), "expected text"))
            elif key == "measures":
                if not isinstance(v, dict) or set(v) - {"alpha"}:
                    out.append((base + (key, m), "expected { alpha = 0.05 }"))
                elif "alpha" in v:
                    check_alpha(v["alpha"], base + (key, m, "alpha"))
    if "task_measure" in table and table["task_measure"] not in TASK_MEASURES:
        out.append((base + ("task_measure",), f"must be one of {', '.join(repr(m) for m in TASK_MEASURES)}, "
                                              f"got {table['task_measure']!r}"))
    if "pour_fraction" in table:
        from ckf.goals import check_params

        try:
            check_params({"pour_fraction": table["pour_fraction"]})
        except ValueError as e:
            out.append((base + ("pour_fraction",), f"{e} (e.g. 0.7: 70 % of the balls in the bowl)"))
    if "correction" in table and table["correction"] not in CORRECTIONS:
        out.append((base + ("correction",), f"unknown correction {table['correction']!r}; use "
                                            + " or ".join(f'"{c}"' for c in CORRECTIONS)
                                            + " (Holm across the primary tests, or none)"))
    for key in ("between", "profile"):
        if key in table and (not isinstance(table[key], str) or not table[key].strip()):
            out.append((base + (key,), "expected a name"))
    return out
