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

A protocol without `[analysis]` gets `AnalysisPlan.default(...)`: Friedman (3+ conditions) or
Wilcoxon (2) for every measure and chi-square for the preference, labelled as the default and
not a declaration.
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
}

#: which tests fit which kind of measure
CATEGORICAL_TESTS = ("chisquare", "exact_multinomial")
WITHIN_TESTS = ("friedman", "anova_rm", "wilcoxon", "ttest")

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

    def for_measure(self, measure: str) -> PlannedTest | None:
        return next((p for p in self.primary if p.measure == measure), None)

    def role(self, measure: str, test: str) -> str:
        """'primary', 'secondary' (another test of a planned measure) or 'exploratory'."""
        p = self.for_measure(measure)
        if p is None:
            return "exploratory"
        return "primary" if p.test == test else "secondary"

    def alpha_for(self, measure: str) -> float:
        p = self.for_measure(measure)
        return p.alpha if p else self.alpha

    @classmethod
    def default(cls, n_conditions: int, measures: Iterable[str]) -> "AnalysisPlan":
        within = "friedman" if n_conditions >= 3 else "wilcoxon"
        prim = tuple(PlannedTest(m, "chisquare" if m == "preference" else within, 0.05,
                                 "default plan (the protocol declares no [analysis] table)")
                     for m in measures)
        return cls(prim, 0.05, declared=False)

    @classmethod
    def from_protocol(cls, raw: dict | None, n_conditions: int,
                      measures: Iterable[str] = ()) -> "AnalysisPlan":
        """The plan a (valid) protocol dict declares, or the default when it has none."""
        table = (raw or {}).get("analysis") if isinstance(raw, dict) else None
        if not isinstance(table, dict) or not table.get("primary"):
            plan = cls.default(n_conditions, measures)
            if isinstance(table, dict):
                plan = dataclasses.replace(plan, between=table.get("between"),
                                           profile=table.get("profile"))
            return plan
        alpha = float(table.get("alpha", 0.05))
        own = table.get("measures") or {}
        why = table.get("rationale") or {}
        prim = tuple(PlannedTest(str(m), str(t), float((own.get(m) or {}).get("alpha", alpha)),
                                 str(why.get(m, ""))) for m, t in table["primary"].items())
        return cls(prim, alpha, True, table.get("between"), table.get("profile"))


def known_measures(instruments: Iterable[str]) -> tuple[str, ...]:
    out = list(BASE_MEASURES)
    for name in instruments:
        out += INSTRUMENT_MEASURES.get(name, ())
    return tuple(out)


def problems(table: Any, n_conditions: int, instruments: Iterable[str]) -> list[tuple[tuple, str]]:
    """[(field path, message)] for an `[analysis]` table; [] when it is valid or absent."""
    if table is None:
        return []
    out: list[tuple[tuple, str]] = []
    base = ("analysis",)
    if not isinstance(table, dict):
        return [(base, f"expected a table, got {type(table).__name__}")]
    allowed = ("alpha", "primary", "rationale", "measures", "between", "profile")
    for k in table:
        if k not in allowed:
            out.append((base + (k,), f"unknown field (known: {', '.join(allowed)})"))

    def check_alpha(v: Any, path: tuple) -> None:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or not 0 < v < 1:
            out.append((path, f"alpha must be a number between 0 and 1 (e.g. 0.05), got {v!r}"))

    if "alpha" in table:
        check_alpha(table["alpha"], base + ("alpha",))
    measures = known_measures(instruments)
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
        if t not in TESTS:
            out.append((path, f"unknown test {t!r}; use one of {', '.join(TESTS)}"))
            continue
        lo, hi = TESTS[t][1]
        if not lo <= n_conditions <= hi:
            alt = "wilcoxon or ttest" if n_conditions == 2 else "friedman or anova_rm"
            out.append((path, f"{t} does not apply to {n_conditions} conditions; use {alt}"))
        if (m == "preference") != (t in CATEGORICAL_TESTS):
            want = CATEGORICAL_TESTS if m == "preference" else WITHIN_TESTS
            out.append((path, f"{t} does not test {m}; use one of {', '.join(want)}"))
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
    for key in ("between", "profile"):
        if key in table and (not isinstance(table[key], str) or not table[key].strip()):
            out.append((base + (key,), "expected a name"))
    return out
