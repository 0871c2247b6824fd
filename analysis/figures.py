"""matplotlib (Agg) figures: each shows every participant as well as the summary.

Per-mode figures: one grey line per participant joining their modes, a dot per value, and the
mean with its t-based 95 % CI (black). The per-skill figure: one dot per skill (its success
percentage), bars for the pooled percentage per skill x mode (Table II).
All figures are FIG_SIZE inches at DPI (960 x 600 pixels).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from analysis.load import MODE_NAMES, TABLE_ORDER, TASK_NAMES  # noqa: E402
from analysis.stats import mean_ci  # noqa: E402
from analysis.tables import table2_numeric  # noqa: E402

FIG_SIZE = (8.0, 5.0)
DPI = 120
COLORS = {"G": "#4C72B0", "K": "#DD8452", "KG": "#55A868"}

#: file name -> (column, y label, title)
PER_MODE = {
    "teaching_time.png": ("teaching_time_s", "Teaching time (s)", "Teaching time per mode"),
    "difficulty.png": ("difficulty", "Difficulty rating", "Perceived difficulty per mode"),
    "robustness.png": ("env_successes", "Planning successes (of environments tried)",
                       "Constraint robustness per mode"),
}


def per_mode_figure(table: pd.DataFrame, column: str, ylabel: str, title: str, path: str | Path,
                    jitter_seed: int = 0) -> Path:
    fig, ax = plt.subplots(figsize=FIG_SIZE, dpi=DPI)
    xs = {c: i for i, c in enumerate(TABLE_ORDER)}
    rng = np.random.default_rng(jitter_seed)
    wide = table.pivot_table(index="participant", columns="condition", values=column,
                             aggfunc="first").reindex(columns=list(TABLE_ORDER))
    jit = {p: rng.uniform(-0.08, 0.08) for p in wide.index}
    n_people = 0
    for p, r in wide.iterrows():
        vals = r.to_numpy(float)
        if not np.isfinite(vals).any():
            continue
        n_people += 1
        x = np.arange(len(TABLE_ORDER)) + jit[p]
        ax.plot(x, vals, color="0.6", lw=0.9, alpha=0.7, zorder=1)   # NaN breaks the line
        ax.scatter(x, vals, c=[COLORS[c] for c in TABLE_ORDER], s=22, alpha=0.85, zorder=2,
                   edgecolors="white", linewidths=0.4)
    for c in TABLE_ORDER:
        v = wide[c].dropna().to_numpy(float)
        if not len(v):
            continue
        m = v.mean()
        lo, hi = mean_ci(v)
        if np.isfinite(lo):
            ax.errorbar(xs[c] + 0.28, m, yerr=[[m - lo], [hi - m]], fmt="o", color="black",
                        capsize=5, ms=7, zorder=3)
        else:
            ax.plot(xs[c] + 0.28, m, "o", color="black", ms=7, zorder=3)
        ax.annotate(f"{m:.1f}", (xs[c] + 0.34, m), fontsize=8, va="center")
    ax.set_xticks(range(len(TABLE_ORDER)))
    ax.set_xticklabels([f"{MODE_NAMES[c]}\n(n={int(wide[c].notna().sum())})" for c in TABLE_ORDER])
    ax.set_xlim(-0.5, len(TABLE_ORDER) - 0.3)
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title}\n(lines: {n_people} participants; black: mean ± 95 % CI)", fontsize=10)
    if column == "env_successes" and table["env_total"].notna().any():
        ax.set_ylim(-0.5, float(table["env_total"].max()) + 0.5)
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def robustness_by_skill_figure(table: pd.DataFrame, path: str | Path) -> Path:
    fig, ax = plt.subplots(figsize=FIG_SIZE, dpi=DPI)
    pooled = table2_numeric(table)
    tasks = list(dict.fromkeys(pooled["task"]))
    ok = table.dropna(subset=["env_successes", "env_total"])
    width = 0.26
    rng = np.random.default_rng(0)
    for j, c in enumerate(TABLE_ORDER):
        for i, task in enumerate(tasks):
            x = i + (j - 1) * width
            r = pooled[(pooled["task"] == task) & (pooled["condition"] == c)].iloc[0]
            if r["total"]:
                ax.bar(x, r["percent"], width * 0.9, color=COLORS[c], alpha=0.45,
                       label=MODE_NAMES[c] if i == 0 else None)
                ax.annotate(f"{r['percent']:.0f}%", (x, r["percent"] + 1.5), ha="center", fontsize=7)
            sub = ok[(ok["task"] == task) & (ok["condition"] == c)]
            pct = 100 * sub["env_successes"] / sub["env_total"]
            ax.scatter(x + rng.uniform(-0.05, 0.05, len(pct)), pct, color=COLORS[c],
                       edgecolors="black", linewidths=0.5, s=20, zorder=3)
    ax.set_xticks(range(len(tasks)))
    ax.set_xticklabels([TASK_NAMES.get(t, t) for t in tasks])
    ax.set_ylabel("Planning success (%)")
    ax.set_ylim(0, 108)
    ax.set_title("Constraint robustness per skill and mode\n(bars: pooled success; dots: one "
                 "participant's skill)", fontsize=10)
    ax.legend(frameon=False, fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, path)


def write_figures(table: pd.DataFrame, out: str | Path, robustness: bool = True) -> list[Path]:
    """All figures into `out`; robustness figures only when the table has robustness results."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    has_rob = robustness and bool(table["env_successes"].notna().any())
    for name, (col, ylabel, title) in PER_MODE.items():
        if col == "env_successes" and not has_rob:
            continue
        paths.append(per_mode_figure(table, col, ylabel, title, out / name))
    if has_rob:
        paths.append(robustness_by_skill_figure(table, out / "robustness_by_skill.png"))
    return paths
