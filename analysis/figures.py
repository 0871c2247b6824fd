"""matplotlib (Agg) figures for a paper: every participant and the summary, in PDF, SVG and PNG.

Each figure is written at two widths, a 3.5 in column (`<name>.png/.pdf/.svg`) and a 7 in page
width (`<name>_wide.*`), with fonts sized for print (8 pt at column width).
- Per-condition figures: one grey line per participant joining their conditions, a dot per
  value; the summary matches the tests: Likert items and bounded scores show the median with
  the interquartile range on the instrument's full scale with its anchors; times and counts the
  mean with its t-based 95 % CI. The teaching-time figure draws the time limit and marks the
  sessions that the limit ended (locked).
- The per-task robustness figure: pooled success proportion per task x condition (bars) with
  n and Wilson 95 % CIs (statsmodels), each participant's skill as a dot; task-valid success
  beside the paper's planning success when the results have it.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from analysis.design import Design, Measure  # noqa: E402
from analysis.estimates import mean_ci, wilson_ci  # noqa: E402
from analysis.tables import table2_numeric  # noqa: E402

WIDTHS = {"": 3.5, "_wide": 7.0}        # file suffix -> width in inches
HEIGHTS = {"": 2.6, "_wide": 3.2}       # file suffix -> height in inches
DPI = 300
FORMATS = ("png", "pdf", "svg")
PALETTE = ("#4C72B0", "#DD8452", "#55A868", "#C44E52", "#8172B3", "#937860", "#DA8BC3")
RC = {"font.size": 8, "axes.titlesize": 8, "axes.labelsize": 8, "xtick.labelsize": 7,
      "ytick.labelsize": 7, "legend.fontsize": 7, "svg.fonttype": "none", "pdf.fonttype": 42}


def colors(design: Design) -> dict[str, str]:
    """One palette colour per condition id, in the design's display order (the same in every figure)."""
    return {c: PALETTE[i % len(PALETTE)] for i, c in enumerate(design.display_order)}


def participant_colors(ids) -> dict[str, tuple]:
    """A distinct colour for every participant: tab10, then tab20, beyond 20 evenly spaced hues
    at alternating lightness (no two participants share a colour)."""
    import colorsys

    ids = list(dict.fromkeys(map(str, ids)))
    n = len(ids)
    if n <= 10:
        cols = [plt.get_cmap("tab10")(i) for i in range(n)]
    elif n <= 20:
        cols = [plt.get_cmap("tab20")(i) for i in range(n)]
    else:
        cols = [colorsys.hls_to_rgb(i / n, 0.38 if i % 2 else 0.55, 0.75) + (1.0,) for i in range(n)]
    return dict(zip(ids, cols))


class FigureLayoutWarning(UserWarning):
    """A figure whose text leaves the canvas or overlaps other text (titles, labels, legends)."""


def layout_problems(fig) -> list[str]:
    """What makes a drawn figure illegible: text or a legend outside the canvas, and overlaps
    among titles, axis labels and legends. [] when legible."""
    from matplotlib.legend import Legend

    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    out = []

    def inside(bb) -> bool:
        return bb.x0 >= -0.5 and bb.y0 >= -0.5 and bb.x1 <= W + 0.5 and bb.y1 <= H + 0.5

    free = list(fig.texts) + [t for ax in fig.axes for t in ax.texts]   # figure text, annotations
    for t in free:
        if t.get_visible() and t.get_text().strip() and not inside(t.get_window_extent(r)):
            out.append(f"text {t.get_text()!r} is outside the canvas")
    labels = []
    for leg in fig.findobj(Legend):
        bb = leg.get_window_extent(r)
        if not inside(bb):
            out.append("a legend is outside the canvas")
        labels.append(("legend", bb))
    for ax in fig.axes:
        for what, t in (("title", ax.title), ("x label", ax.xaxis.label), ("y label", ax.yaxis.label)):
            if t.get_visible() and t.get_text().strip():
                bb = t.get_window_extent(r)
                if not inside(bb):
                    out.append(f"{what} {t.get_text()!r} is outside the canvas")
                labels.append((f"{what} {t.get_text()!r}", bb))
        for axis in (ax.xaxis, ax.yaxis):      # the tick labels drawn: those within the view
            lo, hi = sorted(axis.get_view_interval())
            tol = 1e-9 * max(1.0, abs(hi - lo))
            for tick in axis.get_major_ticks():
                t = tick.label1
                if (lo - tol <= tick.get_loc() <= hi + tol and t.get_visible() and t.get_text().strip()
                        and not inside(t.get_window_extent(r))):
                    out.append(f"tick label {t.get_text()!r} is outside the canvas")
    if fig._suptitle is not None and fig._suptitle.get_text():
        labels.append(("suptitle", fig._suptitle.get_window_extent(r)))
    for i in range(len(labels)):
        for j in range(i + 1, len(labels)):
            (a, ba), (b, bb) = labels[i], labels[j]
            if ba.overlaps(bb) and ba.width * ba.height > 0 and bb.width * bb.height > 0:
                out.append(f"{a} overlaps {b}")
    return out


def _save(fig, out: Path, name: str, formats: tuple[str, ...] = FORMATS) -> list[Path]:
    if not fig.get_layout_engine():
        fig.tight_layout(pad=0.3)
    problems = layout_problems(fig)
    if problems:
        import warnings
        warnings.warn(FigureLayoutWarning(f"{name}: " + "; ".join(problems)), stacklevel=2)
    paths = []
    for fmt in formats:
        p = out / f"{name}.{fmt}"
        fig.savefig(p, dpi=DPI if fmt == "png" else None)
        paths.append(p)
    plt.close(fig)
    return paths


def per_condition_figure(table: pd.DataFrame, m: Measure, design: Design, out: Path, name: str,
                         width: float, height: float, jitter_seed: int = 0,
                         formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Measure `m` per condition: each participant's values joined across conditions over the
    summary (median and IQR for ordinal measures, else mean and 95 % CI); written as
    <out>/<name>.<format> for each format, the paths returned."""
    order = list(design.display_order)
    col = colors(design)
    with plt.rc_context(RC):
        fig, ax = plt.subplots(figsize=(width, height))
        rng = np.random.default_rng(jitter_seed)
        wide = table.pivot_table(index="participant", columns="condition", values=m.key,
                                 aggfunc="first").reindex(columns=order)
        jit = {p: rng.uniform(-0.08, 0.08) for p in wide.index}
        ordinal = m.kind in ("likert", "score")
        # every participant: one line collection and one scatter (not a call per participant)
        from matplotlib.collections import LineCollection

        vals = wide.to_numpy(float)
        xs = np.arange(len(order))[None, :] + np.array([jit[p] for p in wide.index])[:, None]
        segs = [np.column_stack([xs[i, j:j + 2], vals[i, j:j + 2]])
                for i in range(len(vals)) for j in range(len(order) - 1)
                if np.isfinite(vals[i, j:j + 2]).all()]
        many = len(vals) > 100
        ax.add_collection(LineCollection(segs, colors="0.65", linewidths=0.6,
                                         alpha=0.25 if many else 0.7, zorder=1))
        ok = np.isfinite(vals)
        ax.scatter(xs[ok], vals[ok], c=np.array([col[c] for c in order], dtype=object)[np.nonzero(ok)[1]].tolist(),
                   s=4 if many else 10, alpha=0.5 if many else 0.9, zorder=2, edgecolors="white",
                   linewidths=0.3)
        if m.key == "teaching_time_s" and "locked" in table:
            lk = table[table["locked"].fillna(False).astype(bool) & table[m.key].notna()]
            for _, r in lk.iterrows():
                x = order.index(r["condition"]) + jit.get(r["participant"], 0)
                ax.scatter([x], [r[m.key]], marker="x", color="#C00000", s=22, zorder=4,
                           label="locked (limit reached)" if _ == lk.index[0] else None)
        for i, c in enumerate(order):
            v = wide[c].dropna().to_numpy(float)
            if not len(v):
                continue
            if ordinal:
                med, q1, q3 = np.median(v), np.percentile(v, 25), np.percentile(v, 75)
                ax.errorbar(i + 0.27, med, yerr=[[med - q1], [q3 - med]], fmt="s", color="black",
                            capsize=3, ms=4, zorder=3)
                ax.annotate(f"{med:.4g}", (i + 0.37, med), fontsize=6, va="center")
            else:
                mu = v.mean()
                lo, hi = mean_ci(v)
                if np.isfinite(lo):
                    ax.errorbar(i + 0.27, mu, yerr=[[mu - lo], [hi - mu]], fmt="o", color="black",
                                capsize=3, ms=4, zorder=3)
                else:
                    ax.plot(i + 0.27, mu, "o", color="black", ms=4, zorder=3)
                ax.annotate(f"{mu:.3g}" if abs(mu) < 1000 else f"{mu:.0f}", (i + 0.37, mu),
                            fontsize=6, va="center")
        ax.set_xticks(range(len(order)))
        ax.set_xticklabels([f"{tick_name(design.cname(c), width, len(order))}\n(n={int(wide[c].notna().sum())})"
                            for c in order])
        ax.set_xlim(-0.5, len(order) - 0.35)
        summary = "median and IQR" if ordinal else "mean and 95 % CI"
        ax.set_ylabel(m.label)
        ax.set_title(f"{m.label}\n{int(wide.notna().any(axis=1).sum())} participants; "
                     f"black: {summary}", fontsize=7)
        if m.kind == "likert" and m.low is not None and m.high is not None:
            ticks = list(range(int(m.low), int(m.high) + 1))
            labels = [str(t) for t in ticks]
            labels[0] = f"{ticks[0]} {m.anchors[0]}".strip()
            labels[-1] = f"{ticks[-1]} {m.anchors[1]}".strip()
            ax.set_yticks(ticks)
            ax.set_yticklabels(labels)
            ax.set_ylim(m.low - 0.5, m.high + 0.5)
        elif m.kind == "score" and m.low is not None:
            ax.set_ylim(m.low - 0.04 * (m.high - m.low), m.high + 0.04 * (m.high - m.low))
        elif m.kind == "count" and m.high:
            ax.set_ylim(-0.5, m.high + 0.5)
        if m.key == "teaching_time_s" and design.teaching_limit_s:
            lim = design.teaching_limit_s
            ax.axhline(lim, color="#C00000", lw=0.8, ls="--", zorder=0)
            ax.annotate(f"limit {lim:g} s", (len(order) - 0.4, lim), fontsize=6, color="#C00000",
                        ha="right", va="bottom")
            ax.set_ylim(0, lim * 1.08)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(loc="lower right", frameon=False)
        ax.grid(axis="y", alpha=0.3, lw=0.5)
        return _save(fig, out, name, formats)


def robustness_by_task_figure(table: pd.DataFrame, design: Design, out: Path, name: str,
                              width: float, height: float,
                              formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Robustness percentage per task and condition (Table II as bars; task success hatched beside), as
    <out>/<name>.<format> for each format; the paths returned."""
    pooled = table2_numeric(table, design)
    tasks = list(dict.fromkeys(pooled["task"]))
    order = list(design.display_order)
    col = colors(design)
    task_valid = "task_percent" in pooled
    ok = table.dropna(subset=["env_successes", "env_total"])
    per = (2 if task_valid else 1)
    width_bar = 0.8 / (len(order) * per)
    rng = np.random.default_rng(0)
    with plt.rc_context(RC):
        fig, ax = plt.subplots(figsize=(width, height), layout="constrained")
        for j, c in enumerate(order):
            for i, task in enumerate(tasks):
                r = pooled[(pooled["task"] == task) & (pooled["condition"] == c)].iloc[0]
                for h, (pre, hatch) in enumerate((("", None), ("task_", "////"))[:per]):
                    s, t = r[f"{pre}successes"], r[f"{pre}total"]
                    x = i - 0.4 + width_bar * (j * per + h + 0.5)
                    if not t:
                        continue
                    pct = 100 * s / t
                    lo, hi = wilson_ci(s, t)
                    ax.bar(x, pct, width_bar * 0.92, color=col[c] if not hatch else "white",
                           edgecolor=col[c], hatch=hatch, alpha=0.55 if not hatch else 1.0, lw=0.6,
                           label=design.cname(c) if i == 0 and not hatch else None)
                    err = [[max(0.0, pct - 100 * lo)], [max(0.0, 100 * hi - pct)]]  # no -1e-14 at 0 %/100 %
                    ax.errorbar(x, pct, yerr=err, color="black", lw=0.6, capsize=1.5)
                    ax.annotate(f"n={int(r['skills'])}", (x, 1), ha="center", fontsize=5, rotation=90,
                                va="bottom")
                    if not hatch:
                        sub = ok[(ok["task"] == task) & (ok["condition"] == c)]
                        pct_s = 100 * sub["env_successes"] / sub["env_total"]
                        ax.scatter(x + rng.uniform(-0.02, 0.02, len(pct_s)), pct_s, color=col[c],
                                   edgecolors="black", linewidths=0.3, s=7, zorder=3)
        ax.set_xticks(range(len(tasks)))
        ax.set_xticklabels([tick_name(design.task_name(t), width, len(tasks)) for t in tasks])
        ax.set_ylabel("Success (%)")
        ax.set_ylim(0, 105)
        ax.set_title("Robustness per task and condition: pooled bars with Wilson 95 % CIs, a dot "
                     "per skill" + ("; hatched: task-valid" if task_valid else ""), fontsize=6, wrap=True)
        if task_valid:     # one entry for the hatching, not one per condition
            from matplotlib.patches import Patch
            ax.bar([0], [0], width=0, color="white", edgecolor="0.3", hatch="////", lw=0.6,
                   label="task-valid (hatched)")
        fit_legend(fig, ax)
        ax.grid(axis="y", alpha=0.3, lw=0.5)
        return _save(fig, out, name, formats)


def tick_name(name: str, width_in: float, n_ticks: int) -> str:
    """A category name wrapped to the room one tick has (7 pt text, ~4 pt a character)."""
    import textwrap

    room = max(6, int(width_in * 72 * 0.85 / max(1, n_ticks) / 4.0))
    return textwrap.fill(str(name), room, break_long_words=False) if len(str(name)) > room else str(name)


def fit_legend(fig, axes, **kw):
    """A figure legend below the axes (every entry of `axes` once), in as many columns as fit
    the figure's width."""
    seen: dict[str, object] = {}
    for ax in (axes if isinstance(axes, (list, tuple)) else [axes]):
        for h, lab in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(lab, h)
    handles, labels = list(seen.values()), list(seen)
    if not handles:
        return None
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    for ncol in range(len(handles), 0, -1):
        leg = fig.legend(handles, labels, frameon=False, ncol=ncol, loc="outside lower center", **kw)
        if leg.get_window_extent(r).width <= fig.bbox.width * 0.98 or ncol == 1:
            return leg
        leg.remove()
    return None


def figure_measures(table: pd.DataFrame, design: Design) -> list[Measure]:
    """The per-condition figures to draw: the design's measures with data, then robustness."""
    out = [m for m in design.measures() if m.key in table and table[m.key].notna().any()]
    tot = table["env_total"].max() if table["env_total"].notna().any() else None
    for key, label in (("env_successes", "Planning successes"),
                       ("env_task_successes", "Task-valid successes")):
        if key in table and table[key].notna().any():
            out.append(Measure(key, f"{label} (of {tot:g} environments)" if tot else label, "count",
                               0, float(tot) if tot else None))
    return out


def write_figures(table: pd.DataFrame, design: Design, out: str | Path,
                  formats: tuple[str, ...] = FORMATS, runs: pd.DataFrame | None = None) -> dict[str, list[Path]]:
    """Every figure into `out` at both widths in `formats` (PNG always); {figure name: files}.
    `runs`: the per-task rows when `table` has one row per participant x condition over several
    tasks (tasks crossed with conditions); the per-task figure draws them."""
    runs = table if runs is None else runs
    formats = ("png",) + tuple(f for f in formats if f != "png")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, list[Path]] = {}
    for m in figure_measures(table, design):
        name = {"teaching_time_s": "teaching_time", "env_successes": "robustness",
                "env_task_successes": "robustness_task"}.get(m.key, m.key)
        for suffix, w in WIDTHS.items():
            written[name + suffix] = per_condition_figure(table, m, design, out, name + suffix, w,
                                                          HEIGHTS[suffix], formats=formats)
    if table["env_successes"].notna().any():
        for suffix, w in WIDTHS.items():
            written["robustness_by_skill" + suffix] = robustness_by_task_figure(
                runs, design, out, "robustness_by_skill" + suffix, w, HEIGHTS[suffix], formats)
    return written
