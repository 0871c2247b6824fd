"""`TestResult`: one statistical test's outcome, JSON-safe, as every analysis module returns it.

A test that cannot run on the data still returns a `TestResult`, with `p_value=None` and a
`note` saying why: nothing is silently skipped.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pandas as pd


@dataclasses.dataclass
class TestResult:
    """One statistical test's result as the report and stats.json give it: statistic, df, p (and
    Holm-adjusted p), effect size with its CI, an estimate, the role the plan gives it, the APA string,
    a note (why it did not run, when it did not) and details."""

    __test__ = False                # not a pytest test class, whatever its name

    name: str                       # e.g. "teaching_time_s: Friedman"
    test: str                       # "friedman", "anova_rm", "wilcoxon", "ttest", "chisquare", ...
    measure: str = ""
    statistic: float | None = None
    df: float | list[float] | None = None
    p_value: float | None = None
    effect_size: float | None = None
    effect_size_name: str | None = None
    n: int = 0                      # participants (or pairs) the test used
    ci95: list[float] | None = None   # of the effect size (ci95_of says how it was computed)
    ci95_of: str | None = None
    estimate: float | None = None     # the location estimate (HL, mean difference), its CI
    estimate_name: str | None = None
    estimate_ci: list[float] | None = None
    p_adjusted: float | None = None   # Holm, for pairwise tests
    role: str = "exploratory"         # primary / secondary / exploratory (the analysis plan)
    apa: str = ""                     # paste-ready result string
    note: str = ""
    details: dict = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The result as a JSON-safe dict (NaN and infinity as None, numpy scalars as Python)."""
        return clean(dataclasses.asdict(self))

    @property
    def ran(self) -> bool:
        """The test produced a p value (False: not run, its note says why)."""
        return self.p_value is not None


def clean(x: Any) -> Any:
    """JSON-safe: NaN/inf -> None, numpy scalars -> Python."""
    if isinstance(x, dict):
        return {str(k): clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return clean(x.tolist())
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, np.bool_):
        return bool(x)
    if x is pd.NA:
        return None
    return x
