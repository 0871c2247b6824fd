"""The report's blocks written out: report.md, the self-contained report.html, and the lines
`study analyze` prints."""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

import pandas as pd

from analysis import tables
from analysis.design import Design
from analysis.load import Problem
from analysis.report_blocks import fmt_num


def markdown(blocks: list) -> str:
    """report.md's text from the report's blocks."""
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


def html_page(blocks: list, out: Path) -> str:
    """report.html from the report's blocks: one self-contained page (the figures in `out` embedded)."""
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
        lines.append(f"{('mean ' + key)[:24]:24s}" + "".join(f"{fmt_num(d[c]['mean'], 1):>{w}s}" for c in order))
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
