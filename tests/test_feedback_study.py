"""The feedback study end to end (issue 13 item 5): `study simulate --protocol
protocols/robustness-feedback.toml` then `study analyze`; simulated teachers read and act on the
meter; the report's feedback section shows the training score over the teaching time, the box
volumes and the test-set robustness; without a feedback condition the section is absent."""

import math

import pandas as pd
import pytest

from analysis.feedback import feedback_analysis, skill_volume_cm3
from study.cli import main
from study.log import SessionHistory

PROTOCOL = "protocols/robustness-feedback.toml"


@pytest.mark.slow
def test_simulate_and_analyze_the_feedback_study(tmp_path, capsys):
    out, rep = tmp_path / "sim", tmp_path / "report"
    assert main(["simulate", "--protocol", PROTOCOL, "--participants", "2", "--out", str(out), "--seed", "3",
                 "--no-preview"]) == 0
    logged = {}
    for pid in ("S01", "S02"):
        h = SessionHistory.read(out / pid)
        assert h.done
        for c in h.conditions:
            fb = c.teaching.feedback
            if c.condition in ("GF", "KGF"):
                assert c.teaching.feedback_results, (pid, c.condition)
                logged[(pid, c.condition)] = c.teaching.feedback_results
            else:
                assert fb == [] and c.practice.feedback == []  # never without the option
    # the simulated teachers reacted to the meter: they selected the c-keyframe a result named as failing
    # most and changed it (the next GUI change is a resize or a move)
    reactions = 0
    for pid in ("S01", "S02"):
        h = SessionHistory.read(out / pid)
        for c in h.conditions:
            if c.condition not in ("GF", "KGF"):
                continue
            events = sorted([(r.t_mono, 0, r) for r in c.teaching.feedback_results]
                            + [(g.t_mono, 1, g) for g in c.teaching.gui], key=lambda e: (e[0], e[1]))
            last = None
            for i, (_, kind, r) in enumerate(events):
                if kind == 0:
                    last = r
                elif r.event == "selected" and last is not None and last.worst_keyframe == r.index:
                    nxt = next((g for _, k, g in events[i + 1:] if k == 1), None)
                    reactions += nxt is not None and nxt.event in ("resized", "moved")
    assert reactions >= 1
    assert main(["analyze", str(out), "--out", str(rep), "--no-progress"]) == 0
    capsys.readouterr()
    md = (rep / "report.md").read_text()
    assert "## Live robustness feedback" in md
    assert "GUI with feedback (GF)" in md and "K-GUI with feedback (KGF)" in md
    assert "With vs without feedback" in md and "too few for a test" in md  # 2 pairs: no test run
    assert (rep / "feedback_training_score.png").stat().st_size > 10_000
    assert "feedback_training_score.png" in (rep / "report.html").read_text() or "data:image/png" in \
        (rep / "report.html").read_text()
    tl = pd.read_csv(rep / "feedback_timeline.csv")
    n_teach = sum(1 for rs in logged.values() for r in rs if r.phase == "teaching")
    assert len(tl) == n_teach and set(tl["condition"]) == {"GF", "KGF"}
    assert (tl.groupby(["participant", "condition"])["teaching_time_s"].apply(lambda s: s.is_monotonic_increasing)).all()
    fin = pd.read_csv(rep / "feedback_finals.csv")
    assert set(fin["condition"]) == {"G", "GF", "KG", "KGF"} and len(fin) == 8
    for (pid, cid), rs in logged.items():
        row = fin[(fin["participant"] == pid) & (fin["condition"] == cid)].iloc[0]
        last = [r for r in rs if r.phase == "teaching"][-1]
        assert row["final_training_ok"] == last.n_ok and row["evaluations"] == len(tl[(tl.participant == pid)
                                                                                       & (tl.condition == cid)])
    # the test columns come from the 15 TEST scenes (never the training ones)
    assert fin["test_total"].eq(15).all() and fin["test_successes"].between(0, 15).all()
    assert fin["test_task_successes"].notna().all()
    vol = pd.read_csv(rep / "feedback_volumes.csv")
    assert (vol["volume_cm3"] >= 0).all() and set(vol["condition"]) == {"G", "GF", "KG", "KGF"}
    for ext in ("pdf", "svg"):
        assert (rep / f"feedback_training_score.{ext}").stat().st_size > 5_000
    # the replay plots the training score and names the failing practice scenes (issue 26)
    from test_replay import Rec

    rrd = tmp_path / "S01.rrd"
    assert main(["replay", str(out / "S01"), "--save", str(rrd)]) == 0
    r = Rec(rrd)
    results = [x for x in SessionHistory.read(out / "S01").records
               if x.channel == "/feedback" and x.event == "result"]
    score = [v[0] for _, v in r.values("/feedback/training_score", "Scalars:scalars")]
    assert score == [float(x.n_ok) for x in results] and score
    text = [v[0] for _, v in r.values("/feedback/failing_scenes", "TextLog:text")]
    failing = next(x for x in results if x.n_ok < x.n_total)
    name = next(sc["environment"] for sc in failing.scenes if not sc["task_done"])
    assert any(name in t and f"{failing.n_ok}/{failing.n_total}" in t for t in text)
    # and Foxglove gets a plot-able JSON topic of the same numbers
    import json

    from mcap.reader import make_reader

    fox = tmp_path / "S01_foxglove.mcap"
    assert main(["export", "foxglove", str(out / "S01"), str(fox), "--no-progress"]) == 0
    with open(fox, "rb") as fh:
        msgs = [(s.encoding, json.loads(m.data)) for s, _, m in make_reader(fh).iter_messages(topics=["/feedback/score"])]
    assert [m["training_score"] for _, m in msgs] == [x.n_ok for x in results]
    assert all(enc == "jsonschema" for enc, _ in msgs) and name in msgs[results.index(failing)][1]["failing_scenes"]


def test_no_feedback_section_without_a_feedback_condition(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "--participants", "1", "--out", str(out), "--seed", "1", "--no-preview"]) == 0
    assert feedback_analysis(out, evaluate=False) is None
    assert not [m for m in SessionHistory.read(out / "S01").records if m.channel == "/feedback"]


def test_box_volume():
    skill = {"keyframes": [{"half_extents": [0.01, 0.01, 0.01]}, {"half_extents": [0.05, 0.1, 0.005]}]}
    assert math.isclose(skill_volume_cm3(skill), 8 + 200)
