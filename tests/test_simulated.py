"""Simulated participants: complete, deterministic sessions through the real runner and CLI."""

from pathlib import Path

import numpy as np
import pytest

from study.cli import main
from study.log import read_session
from study.recorded import recorded_design
from study.simulated import SimClock, TeacherParams, simulate_participant

VOLATILE = {"t_wall", "created", "software", "planning_time_s", "log_report", "resumed_t_wall", "gap_s",
            "last_t_wall", "protocol_path"}


def strip(x):
    if isinstance(x, dict):
        return {k: strip(v) for k, v in x.items() if k not in VOLATILE}
    if isinstance(x, (list, tuple)):
        return [strip(v) for v in x]
    return x


def test_cli_writes_complete_deterministic_sessions(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["simulate", "--participants", "2", "--out", str(a), "--seed", "4", "--no-preview"]) == 0
    assert "2 simulated" in capsys.readouterr().out
    assert main(["simulate", "--participants", "2", "--out", str(b), "--seed", "4", "--no-preview"]) == 0
    orders = set()
    for pid in ("S01", "S02"):
        la, lb = read_session(a / pid), read_session(b / pid)
        assert la.complete and la.where("/phase", event="enter", phase="done")
        assert strip(la.messages) == strip(lb.messages)  # deterministic except wall times
        start = la.where("/session", event="start")[0]
        assert start["simulated"]["teacher"]["demonstrations"] >= 2
        orders.add(tuple(start["assignment"]["order"]))
        assert len(la.where("/skill", reason="final")) == 3
        assert (a / pid / f"1_{start['assignment']['order'][0]}_platter.json").exists()
        diff = [m["answer"] for m in la.where("/survey", instrument="difficulty")]
        assert len(diff) == 3 and all(1 <= d <= 7 for d in diff)
        (pref,) = la.where("/survey", instrument="preference")
        assert pref["answer"] in ("K", "G", "KG")
        assert la.where("/survey", instrument="comments")[0]["answer"]
        times = [m["teaching_time_s"] for m in la.where("/phase", event="exit", phase="teaching")]
        assert all(30 < t <= 600 for t in times)  # minutes of simulated teaching
    assert len(orders) == 2  # counterbalanced
    # an existing study is never overwritten
    assert main(["simulate", "--participants", "2", "--out", str(a), "--seed", "4", "--no-preview"]) == 1
    assert "--resume" in capsys.readouterr().err
    assert main(["simulate", "--participants", "3", "--out", str(a), "--seed", "4", "--no-preview",
                 "--resume"]) == 0
    assert "1 simulated, 0 resumed, 2 already complete" in capsys.readouterr().out


def _gui_volume(tmp_path, name, params):
    root = tmp_path / name  # separate studies: both get the first order, so the same G task
    simulate_participant(name, 0, str(root), 1, preview=False, params=params)
    log = read_session(root / name)
    (g,) = log.where("/skill", reason="final", condition="G")
    return sum(float(np.prod(k["half_extents"])) for k in g["skill"]["keyframes"]), log


def test_parameters_make_better_or_worse_teachers(tmp_path):
    careful = TeacherParams(skill=0.95, resize_care=1.0, demonstrations=5, time_per_action_s=10)
    careless = TeacherParams(skill=0.2, resize_care=0.0, demonstrations=2, time_per_action_s=10)
    v_good, good = _gui_volume(tmp_path, "GOOD", careful)
    v_bad, bad = _gui_volume(tmp_path, "BAD", careless)
    assert v_good > 1.3 * v_bad  # the careless teacher never resizes the default 5 cm cubes
    assert good.where("/teach/gui", event="resized", condition="G")
    assert not bad.where("/teach/gui", event="resized", condition="G")
    n_demos = lambda log: len(log.where("/teach/kinesthetic", event="demonstration_started", condition="K",
                                        phase="teaching"))
    assert n_demos(good) == 5 and n_demos(bad) == 2


def test_slow_teacher_hits_the_warning(tmp_path):
    slow = TeacherParams(skill=0.8, resize_care=0.8, demonstrations=6, time_per_action_s=45, previews=0)
    simulate_participant("SLOW", 0, str(tmp_path), 2, preview=False, params=slow)
    log = read_session(tmp_path / "SLOW")
    assert log.where("/timer", event="warning")
    assert log.where("/phase", event="enter", phase="done")


def test_simulated_previews_use_the_planner(tmp_path):
    pytest.importorskip("ckf.planning", reason="ckf.planning (issue 3) is not importable yet")
    p = TeacherParams(skill=0.9, resize_care=0.5, demonstrations=2, time_per_action_s=10, previews=1)
    simulate_participant("PRE", 0, str(tmp_path), 5, preview=True, params=p)
    log = read_session(tmp_path / "PRE")
    results = log.where("/preview", event="result")
    assert 1 <= len(results) <= 2  # G and K-GUI, one each at most
    assert all(r["plan"] is not None or r["error"] for r in results)


def test_sim_clock():
    c = SimClock()
    c.advance(5)
    c.advance(-3)
    assert c() == 5


def test_resume_moves_aside_a_log_without_a_start(tmp_path, capsys):
    from study.log import SessionWriter
    SessionWriter(tmp_path / "S01").close()  # killed before the first record was flushed
    assert main(["simulate", "--participants", "1", "--out", str(tmp_path), "--no-preview", "--resume"]) == 0
    assert (tmp_path / "S01.unusable.1" / "session.mcap").exists()
    assert read_session(tmp_path / "S01").where("/phase", event="enter", phase="done")


def test_resumed_teacher_is_the_logged_one(tmp_path):
    """--resume with another --seed continues with the teacher the log names, not a new one."""
    from study.runner import Next, Runner
    from study.simulated import TeacherParams, simulate_participant

    params = TeacherParams(preference="G", previews=0)
    r = Runner(None, "S01", tmp_path, preview="off", background_flush=False,
               simulated={"teacher": params.to_dict(), "seed": 1, "index": 0})
    r.handle(Next())
    r.close()  # interrupted after the introduction
    simulate_participant("S01", 0, str(tmp_path), 99, resume=True, preview=False)
    log = read_session(tmp_path / "S01")
    assert log.where("/survey", instrument="preference")[0]["answer"] == "G"


PROTOCOL_FILES = sorted((Path(__file__).resolve().parent.parent / "protocols").glob("*.toml"))


@pytest.mark.parametrize("path", PROTOCOL_FILES, ids=lambda p: p.stem)
def test_every_shipped_protocol_simulates_end_to_end(tmp_path, capsys, path):
    """`study simulate --protocol X` for every protocol in protocols/ (issue 11 item 5)."""
    from study.log import SessionHistory
    from study.protocol import load_protocol

    proto = load_protocol(path)
    n = len(proto.conditions)
    out = tmp_path / "sim"
    assert main(["simulate", "--protocol", str(path), "--participants", str(n), "--out", str(out), "--seed", "2",
                 "--no-preview"]) == 0
    orders = set()
    for pid in [f"S{i + 1:02d}" for i in range(n)]:
        h = SessionHistory.read(out / pid)
        design = recorded_design(h)
        assert h.done and design.protocol.name == proto.name
        orders.add(h.order)
        if proto.task_assignment == "crossed":  # every condition teaches every task (issue 23)
            assert [c.task for c in h.conditions] == [t for _, t in design.assignment.runs]
            for cid in proto.condition_ids:
                assert sorted(c.task for c in h.conditions if c.condition == cid) == sorted(proto.tasks)
        else:
            assert [c.task for c in h.conditions] == list(proto.tasks)
        for c in h.conditions:
            assert c.final_skill is not None and c.teaching_time_s <= proto.teaching_limit_s
            assert set(c.survey.instruments) == set(proto.surveys_after_condition)
            if "nasa_tlx" in proto.surveys_after_condition:
                tlx = c.survey.by_instrument["nasa_tlx"]
                assert len(tlx) == 6 and all(0 <= v <= 100 and v % 5 == 0 for v in tlx.values())
        assert h.final_survey.answer("preference") in proto.condition_ids
    assert len(orders) == n  # counterbalanced: n participants, n different orders


def test_simulate_refuses_bad_arguments_and_a_second_protocol_in_one_folder(tmp_path, capsys):
    out = tmp_path / "sim"
    for args in (["--seed", "-1"], ["--participants", "0"], ["--participants", "100000"]):
        assert main(["simulate", "--out", str(out), "--no-preview", *args]) == 2
        assert "Fix" in capsys.readouterr().err and not out.exists()
    assert main(["simulate", "--participants", "1", "--out", str(out), "--no-preview"]) == 0
    capsys.readouterr()
    two = Path(__file__).resolve().parent.parent / "protocols" / "two-mode.toml"
    assert main(["simulate", "--participants", "2", "--out", str(out), "--no-preview", "--resume",
                 "--protocol", str(two)]) == 1
    err = capsys.readouterr().err
    assert "another protocol" in err and "kurenkov2015" in err and not (out / "S02").exists()


def test_no_simulated_condition_ends_with_an_empty_skill(tmp_path):
    """A teacher redoes a discarded demonstration, and builds the skill in the K-GUI editor when nothing
    was learned (seed 2 once left an empty K-GUI skill: three demonstrations, all discarded)."""
    from study.log import SessionHistory

    params = TeacherParams(skill=0.95, bad_demo_rate=1.0, demonstrations=3)  # every mistake noticed
    simulate_participant("S01", 0, str(tmp_path), 2, preview=False, params=params)
    h = SessionHistory.read(tmp_path / "S01")
    for c in h.conditions:
        assert c.final_skill.skill["keyframes"], c.condition
        if c.mode in ("kinesthetic", "kgui"):
            assert any(d.status == "discarded" for d in c.teaching.demonstrations)
