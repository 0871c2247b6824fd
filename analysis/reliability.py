"""Internal consistency of the multi-item questionnaires: Cronbach's alpha per scale.

The items come from tidy.csv's item-level columns (`sus_1`..`sus_10`, the six `tlx_*`
subscales). SUS items are scored as the SUS score scores them (odd items x - 1, even items
5 - x), so every item points the same way; the raw TLX subscales already do (performance is
anchored "perfect" to "failure"). Alpha is computed per condition (each participant answers
once per condition, so the rows of one condition are independent) with pingouin's
`cronbach_alpha` and its 95 % CI (Feldt's F-based interval), from complete answers only.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from analysis.design import TLX_SUBSCALES, Design

SUS_ITEMS = tuple(f"sus_{i}" for i in range(1, 11))
TLX_ITEMS = tuple(f"tlx_{k}" for k in TLX_SUBSCALES)
SCALES = {"sus": ("System Usability Scale (10 items, scored)", SUS_ITEMS),
          "nasa_tlx": ("NASA-TLX raw (6 subscales)", TLX_ITEMS)}


def scored_items(table: pd.DataFrame, scale: str) -> pd.DataFrame:
    """The scale's items, each scored in the scale's direction (SUS: x - 1 odd, 5 - x even)."""
    items = SCALES[scale][1]
    d = table[[c for c in items if c in table]].apply(pd.to_numeric, errors="coerce")
    if scale == "sus":
        for i, c in enumerate(items, 1):
            if c in d:
                d[c] = d[c] - 1 if i % 2 else 5 - d[c]
    return d


def own_scales(design: Design) -> dict[str, tuple[str, tuple[str, ...], dict]]:
    """The protocol's own instruments asked after each condition with two or more Likert items:
    {id: (label, item columns, {reversed item: low + high})}."""
    out = {}
    for inst in design.own_in("after"):
        items = inst.likert_items
        if len(items) >= 2:
            out[inst.name] = (f"{inst.title} ({len(items)} items)", tuple(q.id for q in items),
                              {q.id: q.low + q.high for q in items if q.reverse})
    return out


def cronbach(table: pd.DataFrame, design: Design) -> dict[str, Any]:
    """{scale: {label, items, per condition: alpha, ci95, n}} for the scales the table has items of
    (SUS, NASA-TLX and the protocol's own Likert instruments, reverse items reversed)."""
    import pingouin as pg

    out: dict[str, Any] = {}
    own = own_scales(design)
    scales = {**{k: (label, items, None) for k, (label, items) in SCALES.items()},
              **{k: (label, items, rev) for k, (label, items, rev) in own.items()}}
    for scale, (label, items, rev) in scales.items():
        if not all(c in table for c in items):
            continue
        per: dict[str, Any] = {}
        for c in design.ids:
            rows = table[table["condition"] == c]
            if rev is None:
                d = scored_items(rows, scale).dropna()
            else:
                d = rows[list(items)].apply(pd.to_numeric, errors="coerce")
                for col, flip in rev.items():
                    d[col] = flip - d[col]
                d = d.dropna()
            row: dict[str, Any] = {"mode": design.cname(c), "n": int(len(d)), "alpha": None, "ci95": None}
            if len(d) >= 3 and float(d.sum(axis=1).var(ddof=1)) > 0:
                a, ci = pg.cronbach_alpha(data=d)
                if np.isfinite(a):
                    row["alpha"], row["ci95"] = float(a), [float(ci[0]), float(ci[1])]
            else:
                row["note"] = "needs at least 3 complete answers whose totals vary"
            per[c] = row
        if any(r["n"] for r in per.values()):
            out[scale] = {"label": label, "items": list(items), "conditions": per,
                          "method": "pingouin.cronbach_alpha on complete answers, per condition; "
                                    "95 % CI by Feldt's F distribution"}
    return out


def report_lines(rel: dict, design: Design) -> list[str]:
    """One line per scale for the report: Cronbach's alpha with its CI and n in each condition
    (display order), or 'not computed'."""
    from analysis import apa

    lines = []
    for scale in rel.values():
        parts = []
        for c in design.display_order:
            r = scale["conditions"].get(c)
            if not r:
                continue
            parts.append(f"{r['mode']} {apa.bounded(r['alpha'])}{apa.ci(r['ci95'], apa.bounded)} "
                         f"(n = {r['n']})" if r["alpha"] is not None else f"{r['mode']} not computed (n = {r['n']})")
        lines.append(f"{scale['label']}: Cronbach's α " + "; ".join(parts))
    return lines
