"""The report folder and `study analyze`: real files written and read back, real PNGs."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from analysis import figures, load
from analysis.report import build_report, default_out
from analysis.robustness import evaluate_skills
from analysis.synthetic import ConditionSpec, SessionSpec, toy_skill, write_session, write_study
from study.cli import main as study_main

FIGS = ("teaching_time.png", "difficulty.png", "robustness.png", "robustness_by_skill.png")
NO_ROB_FIGS = ("teaching_time.png", "difficulty.png")


def png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


class FakeEvaluator:
    """Successes grow with the first box's size: deterministic, instant, counts its calls."""

    def __init__(self):
        self.evaluated: list[str] = []

    def __call__(self, skills, seed=0, n_jobs=1, progress=True):
        out = []
        for s in skills:
            self.evaluated.append(s.content_hash())
            k = min(15, int(s.keyframes[0].half_extents[0] * 150)) if len(s) else 0
            out.append({"successes": k, "total": 15,
                        "environments": [{"environment": f"{s.task}-{i:02d}", "success": i < k,
                                          "reason": "" if i < k else "no_collision_free_ik"}
                                         for i in range(15)]})
        return out


def test_report_folder_from_sessions(tmp_path):
    write_study(tmp_path / "study", 6)
    ev = FakeEvaluator()
    rep = build_report(tmp_path / "study", evaluator=ev, progress=False,
                       cache_dir=tmp_path / "cache")
    out = tmp_path / "study" / "report"
    assert rep.out == out
    for name in ("tidy.csv", "table1.csv", "table2.csv", "stats.json", "report.md", "report.html",
                 "environments.csv") + FIGS:
        assert (out / name).is_file(), name
    for name in FIGS:
        for suffix, width in figures.WIDTHS.items():
            stem = name[:-4] + suffix
            for fmt in figures.FORMATS:
                assert (out / f"{stem}.{fmt}").stat().st_size > 5_000, (stem, fmt)
            w, h = png_size(out / f"{stem}.png")
            assert (w, h) == (int(width * figures.DPI), int(figures.HEIGHTS[suffix] * figures.DPI))
    st = json.loads((out / "stats.json").read_text())
    for t in st["tests"]:
        assert {"name", "statistic", "df", "p_value", "effect_size", "n"} <= set(t)
    assert st["n_participants"] == 6
    t1 = pd.read_csv(out / "table1.csv", dtype=str, keep_default_na=False)
    assert t1["Participant"].tolist()[-3:] == ["Average", "Standard Deviation", "Total"]
    assert t1.iloc[0]["GUI"].endswith("/15")
    tidy = load.load(out / "tidy.csv").table
    assert len(tidy) == 18 and tidy.env_successes.notna().all()
    # the numbers in table1 are the evaluator's
    kg = rep.data.table.set_index(["participant", "condition"])
    s = kg.loc[("P01", "KG"), "skill"]
    assert t1.iloc[0]["K-GUI"] == f"{min(15, int(s.keyframes[0].half_extents[0] * 150))}/15"
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 5   # 4 per-measure and robustness figures + Kaplan-Meier
    # the tables as LaTeX (booktabs) and as integer counts
    tex = (out / "table1.tex").read_text()
    assert r"\toprule" in tex and r"\bottomrule" in tex and "K-GUI" in tex
    t2 = pd.read_csv(out / "table2.csv")
    assert t2["GUI successes"].dtype.kind == "i" and t2["GUI total"].dtype.kind == "i"
    tidy_raw = pd.read_csv(out / "tidy.csv")
    assert tidy_raw["env_successes"].dtype.kind == "i" and tidy_raw["position"].dtype.kind == "i"
    md = (out / "report.md").read_text()
    assert "## Data problems" in md and "(teaching_time.png)" in md
    assert "Table I" in md and "Kendall's W" in md
    # the primary results come first, labelled
    assert md.index("## Primary results") < md.index("## Preference") < md.index("## Teaching time")
    assert "[primary] teaching_time_s: Friedman" in md and "[secondary]" in md
    assert "report.html" in rep.summary and "preference" in rep.summary
    # K-GUI pre-edit skills were evaluated too
    assert tidy[tidy.condition == "KG"].pre_edit_env_successes.notna().all()
    assert st["pre_vs_post"]["KG"]["n"] == 6

    # second run: everything from the cache, same numbers
    ev2 = FakeEvaluator()
    rep2 = build_report(tmp_path / "study", evaluator=ev2, progress=False,
                        cache_dir=tmp_path / "cache")
    assert ev2.evaluated == [] and rep2.robustness_cached == rep.robustness_evaluated > 0
    assert (out / "table1.csv").read_text() == t1.to_csv(index=False)
    # the report folder is not mistaken for a participant
    assert rep2.data.participants == rep.data.participants
    assert not [p for p in rep2.problems if p.participant == "report"]


def test_cache_is_keyed_by_skill_hash(tmp_path):
    ev = FakeEvaluator()
    a, b = toy_skill("platter", size=0.05), toy_skill("platter", size=0.08)
    same_as_a = toy_skill("platter", size=0.05, name="renamed")
    res, n_new, n_cached = evaluate_skills([a, b, same_as_a], tmp_path, evaluator=ev, progress=False)
    assert n_new == 2 and n_cached == 0 and len(ev.evaluated) == 2
    files = list(tmp_path.rglob("*.json"))
    assert sorted(f.name.split("-seed")[0] for f in files) == sorted([a.content_hash(), b.content_hash()])
    res2, n_new, n_cached = evaluate_skills([b, a], tmp_path, evaluator=ev, progress=False)
    assert n_new == 0 and n_cached == 2 and res2[a.content_hash()]["successes"] == res[a.content_hash()]["successes"]
    # another seed is another cache entry
    _, n_new, _ = evaluate_skills([a], tmp_path, evaluator=ev, progress=False, seed=1)
    assert n_new == 1


def test_cache_is_keyed_by_the_planner_too(tmp_path, monkeypatch):
    """A changed planner (its code, default config or libraries) must not be served the old
    planner's results: the key used to hold only the environment file and a VERSION that
    ckf.robustness never defined."""
    import dataclasses

    from analysis.robustness import environment_key
    from ckf import planning

    ev = FakeEvaluator()
    a = toy_skill("platter", size=0.05)
    key = environment_key("platter")
    evaluate_skills([a], tmp_path, evaluator=ev, progress=False)

    @dataclasses.dataclass
    class BiggerBudget(planning.PlannerConfig):
        max_checks: int = 50_000

    monkeypatch.setattr(planning, "PlannerConfig", BiggerBudget)
    assert environment_key("platter") != key
    _, n_new, n_cached = evaluate_skills([a], tmp_path, evaluator=ev, progress=False)
    assert (n_new, n_cached) == (1, 0)


def test_bad_data_is_reported_not_fatal(tmp_path):
    study = tmp_path / "s"
    write_study(study, 4)
    write_session(study, SessionSpec("P05", ("K", "G", "KG"), [ConditionSpec("K"), ConditionSpec("G")]))
    write_session(study, SessionSpec("P06", ("G", "K", "KG"), [
        ConditionSpec("G", difficulty=None), ConditionSpec("K", skill=None), ConditionSpec("KG")],
        preference=None))
    broken = write_session(study, SessionSpec("P07", ("K", "G", "KG"),
                                              [ConditionSpec(c) for c in ("K", "G", "KG")]))
    broken.write_bytes(broken.read_bytes()[:300])
    rep = build_report(study, tmp_path / "out", evaluator=FakeEvaluator(), progress=False,
                       cache_dir=tmp_path / "cache")
    md = (tmp_path / "out" / "report.md").read_text()
    problems = md.split("## Data problems")[1].split("## ")[0]
    for who, what in (("P05", "missing_condition"), ("P06", "blank_answer"), ("P06", "no_skill"),
                      ("P07", "damaged_log")):
        assert who in problems and what in problems, (who, what)
    assert "P05" in rep.summary and "data problem" in rep.summary
    st = rep.stats
    fr = next(t for t in st["tests"] if t["name"] == "difficulty: Friedman")
    assert fr["n"] == 4 and {"P05", "P06"} <= set(fr["details"]["excluded_participants"])
    rob = next(t for t in st["tests"] if t["name"] == "env_successes: Friedman")
    assert rob["n"] == 4                       # P06's K has no skill
    assert sum(st["preference_counts"].values()) == 4   # P05 never answered, P06 left it blank
    t1 = pd.read_csv(tmp_path / "out" / "table1.csv", dtype=str, keep_default_na=False).set_index("Participant")
    assert t1.loc["P06", "Kinesthetic"] == "NA" and t1.loc["P05", "K-GUI"] == "NA"


def test_cli_on_a_csv_without_robustness(tmp_path, capsys):
    p = tmp_path / "results.csv"
    lines = ["participant,condition,position,skill,teaching_time_s,difficulty,preference,env_successes,env_total"]
    orders = ["G-KG-K", "K-G-KG", "KG-K-G", "G-K-KG", "K-KG-G"]
    tasks = ["platter", "pour", "box"]
    for i, order in enumerate(orders):
        for pos, c in enumerate(order.split("-"), 1):
            lines.append(f"P{i + 1},{c},{pos},{tasks[pos - 1]},{100 + 37 * i + 20 * pos},{(i + pos) % 7 + 1},"
                         f"{['KG', 'K', 'KG', 'G', 'KG'][i]},{(3 * i + 5 * pos) % 16},15")
    p.write_text("\n".join(lines) + "\n")
    assert default_out(p) == tmp_path / "results_report"
    assert study_main(["analyze", str(p), "--no-robustness", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "preference: GUI 1, Kinesthetic 1, K-GUI 3" in text and "χ²(2, N = 5)" in text
    assert "mean teaching_time_s" in text and "results_report" in text
    out = tmp_path / "results_report"
    for name in ("table1.csv", "table2.csv", "stats.json", "report.md", "report.html") + FIGS:
        assert (out / name).is_file(), name
    t2 = pd.read_csv(out / "table2.csv").set_index("Skill Type")
    # platter: P1 G, P2 K, P3 KG, P4 G, P5 K
    g = [(3 * 0 + 5) % 16, (3 * 3 + 5) % 16]
    assert t2.loc["Platter", "GUI"] == pytest.approx(round(100 * sum(g) / 30, 1))
    assert "every session" not in (out / "report.md").read_text()  # a CSV has rows, not sessions


def test_cli_errors_are_messages(tmp_path, capsys):
    assert study_main(["analyze", str(tmp_path / "nope")]) == 2
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    assert study_main(["analyze", str(bad), "--no-robustness"]) == 2
    assert "missing column" in capsys.readouterr().err


def test_never_writes_into_a_participant_folder(tmp_path):
    write_study(tmp_path, 2)
    with pytest.raises(ValueError, match="participant"):
        build_report(tmp_path, tmp_path / "P01", robustness=False, progress=False)


def _real_robustness():
    try:
        import ckf.robustness  # noqa: F401
    except Exception:
        return False
    return True


@pytest.mark.slow
@pytest.mark.skipif(not _real_robustness(), reason="ckf.robustness is not available")
def test_real_robustness_two_skills_cached(tmp_path):
    skills = [toy_skill("platter", size=0.05), toy_skill("platter", size=0.1)]
    res, n_new, _ = evaluate_skills(skills, tmp_path, n_jobs=1, progress=False)
    assert n_new == 2
    for s in skills:
        r = res[s.content_hash()]
        assert r["total"] == 15 and 0 <= r["successes"] <= 15 and len(r["environments"]) == 15
        assert "success" in r["environments"][0]
    res2, n_new, n_cached = evaluate_skills(skills, tmp_path, n_jobs=1, progress=False)
    assert (n_new, n_cached) == (0, 2)
    assert res2[skills[0].content_hash()]["successes"] == res[skills[0].content_hash()]["successes"]


@pytest.mark.slow
def test_study_analyze_subprocess_on_sessions(tmp_path):
    write_study(tmp_path / "s", 3)
    r = subprocess.run([sys.executable, "-m", "study.cli", "analyze", str(tmp_path / "s"),
                        "--no-robustness", "--out", str(tmp_path / "rep")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "report:" in r.stdout and (tmp_path / "rep" / "report.html").is_file()


class TaskEvaluator(FakeEvaluator):
    """Also reports task-valid successes (contract C3): planned and does the task."""

    def __call__(self, skills, seed=0, n_jobs=1, progress=True):
        out = super().__call__(skills, seed, n_jobs, progress)
        for r in out:
            r["task_successes"] = max(0, r["successes"] - 3)
        return out


def test_task_valid_success_beside_the_papers_measure(tmp_path):
    write_study(tmp_path / "s", 6)
    rep = build_report(tmp_path / "s", tmp_path / "out", evaluator=TaskEvaluator(), progress=False,
                       cache_dir=tmp_path / "cache", figure_formats=("png",))
    t = rep.data.table
    assert (t["env_task_successes"] == (t["env_successes"] - 3).clip(lower=0)).all()
    t1 = pd.read_csv(tmp_path / "out" / "table1.csv", dtype=str, keep_default_na=False)
    cols = list(t1.columns)
    assert cols[2:4] == ["GUI", "GUI, task-valid"]          # the paper's measure first
    t2 = pd.read_csv(tmp_path / "out" / "table2.csv")
    assert t2["GUI task-valid successes"].dtype.kind == "i"
    md = (tmp_path / "out" / "report.md").read_text()
    assert md.index("Planning successes in the task's test environments") < md.index("Task-valid successes")
    assert "env_task_successes: Friedman" in md
    st = rep.stats
    assert st["task_robustness_totals"]["G"]["successes"] == int(t.loc[t.condition == "G", "env_task_successes"].sum())
    # the cache keeps task_successes; an old cached result without it reads as missing, not 0
    rep2 = build_report(tmp_path / "s", tmp_path / "out2", evaluator=FakeEvaluator(), progress=False,
                        cache_dir=tmp_path / "cache", figure_formats=("png",))
    assert rep2.data.table["env_task_successes"].notna().all()
    rep3 = build_report(tmp_path / "s", tmp_path / "out3", evaluator=FakeEvaluator(), progress=False,
                        cache_dir=tmp_path / "cache-old", figure_formats=("png",))
    assert rep3.data.table["env_task_successes"].isna().all()


@pytest.mark.slow
def test_report_on_a_simulated_study(tmp_path):
    """`study simulate` (the real runner) -> `study analyze` through the CLI: the report a
    researcher reads, with the plan's primary results first and every statistic labelled."""
    sim = tmp_path / "sim"
    r = subprocess.run([sys.executable, "-m", "study.cli", "simulate", "--participants", "6",
                        "--out", str(sim), "--seed", "0", "--no-preview"],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    rep = build_report(sim, tmp_path / "rep", evaluator=FakeEvaluator(), progress=False,
                       cache_dir=tmp_path / "cache", figure_formats=("png",))
    st = rep.stats
    assert st["n_participants"] == 6 and st["design"]["name"] == "kurenkov2015"
    prim = {(t["measure"], t["test"]) for t in st["tests"] if t["role"] == "primary"}
    assert prim == {("preference", "chisquare"), ("teaching_time_s", "friedman"),
                    ("difficulty", "friedman"), ("env_successes", "friedman")}
    anova = next(t for t in st["tests"] if t["test"] == "anova_rm" and t["measure"] == "teaching_time_s")
    assert {"epsilon_gg", "p_gg", "epsilon_hf", "p_hf", "mauchly_w", "p_uncorrected"} <= set(anova["details"])
    for t in st["tests"]:
        if t["test"] == "wilcoxon" and t["p_value"] is not None:
            assert t["n"] == t["details"]["n_nonzero"] and t["estimate_ci"] is not None
    mm = st["order"]["teaching_time_s"]["mixed_model"]["models"]
    assert {"condition", "condition + position"} <= set(mm)
    assert st["confound"]["task_is_position"] is True
    md = (tmp_path / "rep" / "report.md").read_text()
    assert md.index("## Primary results") < md.index("## Teaching time") < md.index("## Order and carry-over")
    assert "limit" in md and "Data problems" in md and "Greenhouse-Geisser" in md


def test_one_shared_cache_and_no_cache(tmp_path, monkeypatch):
    """The cache is one folder under the user's cache (XDG_CACHE_HOME), shared by reports with
    different --out; --no-cache evaluates again and stores nothing."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    write_study(tmp_path / "s", 3)
    ev = FakeEvaluator()
    build_report(tmp_path / "s", tmp_path / "a", evaluator=ev, progress=False, figure_formats=("png",))
    n = len(ev.evaluated)
    assert n > 0 and list((tmp_path / "xdg" / "ckf-study" / "robustness").rglob("*.json"))
    assert not (tmp_path / "a" / ".cache").exists()
    rep = build_report(tmp_path / "s", tmp_path / "b", evaluator=ev, progress=False, figure_formats=("png",))
    assert len(ev.evaluated) == n and rep.robustness_cached == n          # another --out: cached
    ev2 = FakeEvaluator()
    empty = tmp_path / "never"
    rep = build_report(tmp_path / "s", tmp_path / "c", evaluator=ev2, progress=False,
                       figure_formats=("png",), use_cache=False, cache_dir=empty)
    assert len(ev2.evaluated) == n and not empty.exists() and rep.robustness_cached == 0


def test_runs_the_limit_ended_are_counted_as_censored_times(tmp_path, capsys):
    p = tmp_path / "results.csv"
    lines = ["participant,condition,position,skill,teaching_time_s,locked,difficulty,preference"]
    for i, order in enumerate(["G-KG-K", "K-G-KG", "KG-K-G", "G-K-KG", "K-KG-G", "KG-G-K"]):
        for pos, c in enumerate(order.split("-"), 1):
            locked = c == "G" and i < 4             # four GUI runs ran into the 600 s limit
            lines.append(f"P{i + 1},{c},{pos},{['platter', 'pour', 'box'][pos - 1]},"
                         f"{600 if locked else 300 + 20 * i + pos},{str(locked).lower()},{pos + 1},K")
    p.write_text("\n".join(lines) + "\n")
    assert study_main(["analyze", str(p), "--no-robustness", "--no-progress"]) == 0
    capsys.readouterr()
    md = (tmp_path / "results_report" / "report.md").read_text()
    assert "Runs that the teaching limit ended: GUI 4 of 6, Kinesthetic 0 of 6, K-GUI 0 of 6." in md
    assert "right-censored" in md
    st = json.loads((tmp_path / "results_report" / "stats.json").read_text())
    assert st["locked"]["G"] == {"locked": 4, "n": 6}
