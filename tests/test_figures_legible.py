"""Every figure the report writes is legible: no text or legend outside the canvas, no title,
label or legend overlapping another (analysis.figures.layout_problems, run on every save), distinct
colours per participant, PNG + PDF + SVG."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from analysis import feedback, figures, power, survival
from analysis.design import ConditionInfo, Design

THREE = Design((ConditionInfo("K", "Kinesthetic"), ConditionInfo("G", "GUI"), ConditionInfo("KG", "K-GUI")),
               ("platter", "pour", "box"), 600.0, instruments_after=("difficulty", "sus"))   # a Likert item and a 0-100 score


def _table(n=12, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        for pos, c in enumerate(("K", "G", "KG"), 1):
            t = float(min(600, rng.uniform(150, 700)))
            k = int(rng.binomial(15, 0.6))
            r = {"participant": f"P{i + 1:02d}", "condition": c, "position": pos, "order": "K-G-KG",
                 "task": ("platter", "pour", "box")[pos - 1], "teaching_time_s": t, "locked": t >= 600,
                 "difficulty": int(rng.integers(1, 8)), "env_successes": k, "env_total": 15,
                 "env_task_successes": int(k * 0.7), "sus_score": float(rng.uniform(20, 95)),
                 "preference": "KG"}
            rows.append(r)
    return pd.DataFrame(rows)


def _no_layout_warnings(record):
    bad = [str(w.message) for w in record if issubclass(w.category, figures.FigureLayoutWarning)]
    assert not bad, bad


def test_layout_problems_catches_a_clipped_legend_and_an_overlap():
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(3.5, 2.6))
    ax.plot([0, 1], [0, 1], label="a very long legend entry that cannot fit " * 2)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.3))
    ax.set_title("title")
    probs = figures.layout_problems(fig)
    assert any("legend is outside the canvas" in p for p in probs)
    ax.get_legend().remove()
    ax.set_ylabel("a y label long enough to run into the title " * 3)
    assert figures.layout_problems(fig)
    plt.close(fig)


def test_every_report_figure_is_legible_in_three_formats(tmp_path):
    t = _table()
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        written = figures.write_figures(t, THREE, tmp_path, ("png",))   # the check is format-free
        km = survival.kaplan_meier(t, THREE)
        km_files = survival.write_figures(km, THREE, tmp_path, figures.FORMATS)
    _no_layout_warnings(rec)
    assert "robustness_by_skill" in written and "sus_score_wide" in written
    for paths in km_files.values():
        assert sorted(p.suffix for p in paths) == [".pdf", ".png", ".svg"]
        assert all(p.stat().st_size > 3000 for p in paths)


def test_long_condition_names_wrap_inside_the_canvas(tmp_path):
    four = Design(tuple(ConditionInfo(c, n) for c, n in (("G", "GUI"), ("GF", "GUI with feedback"),
                                                          ("KG", "K-GUI"), ("KGF", "K-GUI with feedback"))),
                  ("platter",), 600.0)
    rows = [{"participant": f"P{i}", "condition": c, "position": j + 1, "order": "", "task": "platter",
             "teaching_time_s": 100.0 + 10 * i + j, "locked": False, "difficulty": (i + j) % 7 + 1,
             "env_successes": np.nan, "env_total": np.nan}
            for i in range(4) for j, c in enumerate(("G", "GF", "KG", "KGF"))]
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        figures.write_figures(pd.DataFrame(rows), four, tmp_path, ("png",))
    _no_layout_warnings(rec)


def test_feedback_figure_has_a_colour_per_participant_and_every_format(tmp_path):
    n = 14
    tl, vol = [], []
    for i in range(n):
        pid = f"S{i + 1:02d}"
        for k, t in enumerate(np.linspace(10, 500, 8)):
            tl.append({"participant": pid, "condition": "F", "teaching_time_s": t, "n_ok": min(15, k + i % 4),
                       "n_total": 15})
            for cid in ("F", "K"):
                vol.append({"participant": pid, "condition": cid, "mode": "kinesthetic", "teaching_time_s": t,
                            "volume_cm3": 5000.0 / (k + 1) ** 2 + (i + 1)})
    fa = feedback.FeedbackAnalysis([{"id": "F", "name": "Kinesthetic + feedback", "mode": "kinesthetic",
                                     "feedback": "robustness"},
                                    {"id": "K", "name": "Kinesthetic", "mode": "kinesthetic", "feedback": "none"}],
                                   pd.DataFrame(tl), pd.DataFrame(vol), pd.DataFrame(), [], [])
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        files = feedback.write(fa, tmp_path)
    _no_layout_warnings(rec)
    assert {"feedback_training_score.png", "feedback_training_score.pdf",
            "feedback_training_score.svg"} <= set(files)
    cols = figures.participant_colors([f"S{i + 1:02d}" for i in range(n)])
    assert len(set(cols.values())) == n
    many = figures.participant_colors([f"P{i}" for i in range(37)])
    assert len(set(many.values())) == 37


def test_power_figure_is_legible(tmp_path):
    rows = []
    for meas, test in (("preference", "chisquare"), ("teaching_time_s", "friedman"),
                       ("difficulty", "friedman")):
        for meth in ("resample", "parametric"):
            for n in range(2, 31):
                p = 1 - np.exp(-n / 10)
                rows.append(power.PowerRow(meas, test, n, p, max(0, p - .03), min(1, p + .03), meth,
                                           n in (6, 10, 20, 30)))
    res = power.PowerResult(rows, {}, (2, 30), [])
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        paths = power.figure(res, tmp_path)
    _no_layout_warnings(rec)
    assert sorted(p.suffix for p in paths) == [".pdf", ".png", ".svg"]
