"""analysis.load: session logs (written here with the study's log writer, per docs/log-format.md) and CSVs."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader

from analysis import load
from analysis.synthetic import ConditionSpec, SessionSpec, toy_skill, write_session, write_study
from ckf.skill import Skill
from study.log.records import KinestheticRecord, PhaseRecord, SessionRecord, SkillRecord, SurveyRecord


def _kinds(data, participant=None, condition=None):
    return {p.kind for p in data.problems
            if (participant is None or p.participant == participant)
            and (condition is None or p.condition == condition)}


def test_complete_sessions_give_one_row_per_participant_and_condition(tmp_path):
    skill_g = toy_skill("pour", n=3, size=0.07)
    spec = SessionSpec("P01", ("K", "G", "KG"), [
        ConditionSpec("K", teaching_time_s=111.5, difficulty=2, n_demonstrations=4),
        ConditionSpec("G", teaching_time_s=222.0, difficulty=6, n_gui_edits=5, skill=skill_g),
        ConditionSpec("KG", teaching_time_s=333.0, difficulty=4, n_demonstrations=2, n_gui_edits=1),
    ], preference="KG", comments="GUI is precise")
    write_session(tmp_path, spec)
    write_study(tmp_path / "other", 1)   # a folder of sessions is not itself a session
    data = load.load(tmp_path)
    t = data.table
    assert list(t.columns) == list(load.COLUMNS)
    assert len(t) == 3 and set(t.condition) == {"K", "G", "KG"}
    assert data.problems == [] or _kinds(data) == {"no_log"}  # `other/` holds a study, not a log
    r = t.set_index("condition")
    assert r.loc["K", "position"] == 1 and r.loc["KG", "position"] == 3
    assert r.loc["G", "task"] == "pour" and r.loc["KG", "task"] == "box"
    assert r.loc["K", "order"] == "K-G-KG" and r.loc["K", "mode"] == "Kinesthetic"
    assert r.loc["K", "teaching_time_s"] == 111.5 and r.loc["G", "difficulty"] == 6
    assert r.loc["K", "n_demonstrations"] == 4 and r.loc["G", "n_demonstrations"] == 0
    assert r.loc["G", "n_gui_edits"] == 5 and r.loc["K", "n_gui_edits"] == 0
    assert r.loc["G", "n_keyframes"] == 3
    assert set(t.preference) == {"KG"}
    assert "GUI is precise" in r.loc["K", "comments"]
    assert isinstance(r.loc["G", "skill"], Skill) and r.loc["G", "skill"] == skill_g
    assert r.loc["G", "skill_hash"] == skill_g.content_hash()
    assert isinstance(r.loc["KG", "pre_edit_skill"], Skill)
    assert r.loc["K", "pre_edit_skill"] is None
    assert r.loc["KG", "pre_edit_skill"].content_hash() != r.loc["KG", "skill"].content_hash()


def test_missing_condition_is_reported(tmp_path):
    write_session(tmp_path, SessionSpec("P02", ("G", "K", "KG"),
                                        [ConditionSpec("G"), ConditionSpec("K")]))
    data = load.load(tmp_path)
    assert sorted(data.table.condition) == ["G", "K"]
    assert "missing_condition" in _kinds(data, "P02", "KG")
    assert "blank_answer" in _kinds(data, "P02")          # the final survey never happened
    assert data.table.preference.isna().all()


def test_blank_survey_answers_are_missing_values_and_reported(tmp_path):
    write_session(tmp_path, SessionSpec("P03", ("K", "G", "KG"), [
        ConditionSpec("K", difficulty=None), ConditionSpec("G", difficulty="  "),
        ConditionSpec("KG", difficulty="hard")], preference=""))
    data = load.load(tmp_path)
    assert data.table.difficulty.isna().all()
    assert data.table.preference.isna().all()
    assert "blank_answer" in _kinds(data, "P03", "K") and "blank_answer" in _kinds(data, "P03", "G")
    assert "bad_answer" in _kinds(data, "P03", "KG")
    assert any("preference question left blank" in p.message for p in data.problems)


@pytest.mark.parametrize("answer,expected", [("K", "K"), ("kinesthetic", "K"), ("GUI", "G"),
                                             ("K-GUI", "KG"), ("Kin+GUI", "KG"), ("kg", "KG"),
                                             ("robot", None), (None, None)])
def test_normalize_preference(answer, expected):
    assert load.normalize_preference(answer) == expected


def test_session_without_a_skill(tmp_path):
    write_session(tmp_path, SessionSpec("P04", ("KG", "G", "K"), [
        ConditionSpec("KG", skill=None, pre_edit_skill=None), ConditionSpec("G"), ConditionSpec("K")]))
    data = load.load(tmp_path)
    r = data.table.set_index("condition")
    assert r.loc["KG", "skill"] is None and pd.isna(r.loc["KG", "skill_hash"])
    assert isinstance(r.loc["G", "skill"], Skill)
    msgs = [p.message for p in data.problems if p.condition == "KG"]
    assert any("no final skill" in m for m in msgs) and any("pre-edit" in m for m in msgs)
    assert pd.isna(r.loc["KG", "n_keyframes"])


def test_final_skill_recovered_from_the_json_beside_the_log_is_reported(tmp_path):
    write_session(tmp_path, SessionSpec("P05", ("K", "G", "KG"), [
        ConditionSpec("K", skill=None), ConditionSpec("G"), ConditionSpec("KG")]))
    s = toy_skill("platter", n=4)
    s.save(tmp_path / "P05" / "1_K_platter.json")
    data = load.load(tmp_path)
    r = data.table.set_index("condition")
    assert r.loc["K", "skill"] == s
    assert any("1_K_platter.json" in p.message for p in data.problems)


def test_truncated_and_garbage_logs_never_crash(tmp_path):
    paths = write_study(tmp_path, 3)
    b = paths[1].read_bytes()
    with open(paths[1], "rb") as f:  # cut in a middle chunk (the summary after the chunks is most of the file)
        chunks = sorted(c.chunk_start_offset for c in make_reader(f).get_summary().chunk_indexes)
    paths[1].write_bytes(b[: chunks[len(chunks) // 2] + 40])
    paths[2].write_bytes(b"not an mcap file at all" * 4)
    data = load.load(tmp_path)
    assert set(data.table.participant) <= {"P01", "P02"}
    assert (data.table.participant == "P01").sum() == 3
    assert "damaged_log" in _kinds(data, "P02")
    assert "unreadable_log" in _kinds(data, "P03")
    # whatever was recovered from P02 is marked incomplete, not silently complete
    p2 = data.table[data.table.participant == "P02"]
    assert len(p2) < 3 or p2.preference.isna().all()


def test_unfinished_log_without_footer(tmp_path):
    write_session(tmp_path, SessionSpec("P06", ("K", "G", "KG"),
                                        [ConditionSpec(c) for c in ("K", "G", "KG")]), finish=False)
    data = load.load(tmp_path)
    # chunks closed before the kill are kept; everything read is reported as salvage
    assert "damaged_log" in _kinds(data, "P06")


def test_a_log_written_by_the_study_writer_reads(tmp_path):
    log = pytest.importorskip("study.log")
    w = log.SessionWriter(tmp_path / "P07", background_flush=False)
    w.write(SessionRecord.of(event="start", participant="P07", protocol={}, protocol_path="x", protocol_sha256="0",
                             software={}, simulated=True,
                             assignment={"order": ["G", "K", "KG"], "order_index": 2, "tasks": ["platter", "pour", "box"],
                                         "method": "test"}))
    s = toy_skill("platter")
    w.write(PhaseRecord.of(event="enter", phase="teaching", condition="G", position=1, task="platter"))
    w.write(SkillRecord.of(reason="final", condition="G", position=1, task="platter", skill=s.to_dict(),
                           skill_hash=s.content_hash()))
    w.write(PhaseRecord.of(event="exit", phase="teaching", condition="G", position=1, task="platter",
                           teaching_time_s=42.0, locked=False))
    w.write(SurveyRecord.of(instrument="difficulty", condition="G", question_id="difficulty", question="?",
                            answer=5))
    w.close()
    data = load.load(tmp_path)
    r = data.table.set_index("condition")
    assert r.loc["G", "teaching_time_s"] == 42.0 and r.loc["G", "difficulty"] == 5
    assert r.loc["G", "skill"] == s
    assert {"missing_condition"} <= _kinds(data, "P07")


def test_resume_segments_are_read_in_order(tmp_path):
    spec = SessionSpec("P08", ("K", "G", "KG"), [ConditionSpec("K", teaching_time_s=50)])
    write_session(tmp_path, spec)
    # a second segment with the rest (as a resumed run writes it)
    seg = tmp_path / "seg"
    write_session(seg, SessionSpec("P08", ("K", "G", "KG"),
                                   [ConditionSpec(c, teaching_time_s=70) for c in ("K", "G", "KG")]))
    shutil.move(seg / "P08" / "session.mcap", tmp_path / "P08" / "session.1.mcap")
    shutil.rmtree(seg)
    assert [p.name for p in load.session_segments(tmp_path / "P08")] == ["session.mcap", "session.1.mcap"]
    data = load.load(tmp_path)
    r = data.table.set_index("condition")
    assert len(r) == 3 and r.loc["K", "teaching_time_s"] == 70   # the later segment wins
    assert r.loc["KG", "preference"] == "KG"


CSV_HEADER = ("participant,condition,position,skill,teaching_time_s,difficulty,preference,"
              "env_successes,env_total")


def test_csv_round_trip_through_the_tidy_export(tmp_path):
    write_study(tmp_path / "s", 4)
    data = load.load(tmp_path / "s")
    t = data.table.copy()
    t["env_successes"] = np.arange(len(t)) % 16
    t["env_total"] = 15.0
    data.table = t
    data.export().to_csv(tmp_path / "tidy.csv", index=False)
    back = load.load(tmp_path / "tidy.csv")
    assert back.kind == "csv" and back.problems == []
    cols = ["participant", "condition", "position", "task", "teaching_time_s", "difficulty",
            "preference", "env_successes", "env_total", "n_demonstrations", "n_gui_edits", "order"]
    a = t[cols].sort_values(["participant", "condition"]).reset_index(drop=True)
    b = back.table[cols].sort_values(["participant", "condition"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b, check_dtype=False)


def test_csv_problems(tmp_path):
    p = tmp_path / "r.csv"
    p.write_text(CSV_HEADER + "\n"
                 "A,Kinesthetic,1,platter,100,3,K-GUI,10,15\n"
                 "A,GUI,2,pour,120,,K-GUI,20,15\n"        # blank difficulty; impossible 20/15
                 "A,KG,3,box,,4,K-GUI,5,15\n"              # blank time
                 "A,KG,3,box,1,4,K-GUI,5,15\n"             # duplicate
                 "B,K,1,platter,90,2,GUI,,15\n"            # no robustness; B lacks G and KG
                 ",K,1,platter,90,2,GUI,3,15\n"            # no participant
                 "C,K,1,platter,abc,2,,3,15\n")            # bad number, blank preference
    data = load.load(p)
    t = data.table.set_index(["participant", "condition"])
    assert t.loc[("A", "K"), "difficulty"] == 3 and t.loc[("A", "K"), "preference"] == "KG"
    assert math.isnan(t.loc[("A", "G"), "difficulty"]) and math.isnan(t.loc[("A", "G"), "env_successes"])
    assert math.isnan(t.loc[("A", "KG"), "teaching_time_s"])
    assert math.isnan(t.loc[("B", "K"), "env_successes"])
    assert math.isnan(t.loc[("C", "K"), "teaching_time_s"])
    assert len(t) == 5
    kinds = [p.kind for p in data.problems]
    for k in ("blank_answer", "bad_answer", "no_teaching_time", "bad_row", "missing_condition", "no_skill"):
        assert k in kinds, k
    assert t.loc[("A", "K"), "order"] == "K-G-KG"


def test_csv_impossible_pre_edit_count_is_reported_not_used(tmp_path):
    """An impossible K-GUI pre-edit count (20 of 15) used to enter the before/after comparison."""
    from analysis.stats import analyze

    p = tmp_path / "r.csv"
    p.write_text(CSV_HEADER + ",pre_edit_env_successes,pre_edit_env_total\n"
                 "A,KG,1,platter,100,3,KG,10,15,20,15\n"
                 "B,KG,1,platter,100,3,KG,9,15,8,15\n"
                 "C,KG,1,platter,100,3,KG,7,15,6,15\n")
    data = load.load(p)
    t = data.table.set_index("participant")
    assert math.isnan(t.loc["A", "pre_edit_env_successes"]) and math.isnan(t.loc["A", "pre_edit_env_total"])
    assert any(q.kind == "bad_answer" and q.participant == "A" and "pre_edit" in q.message
               for q in data.problems)
    assert analyze(data.table, data.design)["pre_vs_post"]["KG"]["n"] == 2


def test_csv_without_required_columns_says_which(tmp_path):
    p = tmp_path / "r.csv"
    p.write_text("participant,condition\nA,K\n")
    with pytest.raises(ValueError, match="missing column.*position"):
        load.load(p)


def test_loading_a_path_that_does_not_exist(tmp_path):
    with pytest.raises(FileNotFoundError):
        load.load(tmp_path / "nope")


def _simulate_available() -> bool:
    try:
        import study.commands.simulate  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.slow
@pytest.mark.skipif(not _simulate_available(), reason="`study simulate` is not built yet")
def test_real_simulated_sessions(tmp_path):
    out = tmp_path / "sim"
    r = subprocess.run([sys.executable, "-m", "study.cli", "simulate", "--participants", "3",
                        "--out", str(out), "--seed", "0", "--no-preview"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    data = load.load(out)
    t = data.table
    assert len(t) == 9 and set(t.participant.map(str)) and set(t.condition) == {"K", "G", "KG"}
    assert t.teaching_time_s.notna().all() and t.difficulty.notna().all()
    assert t.skill.map(lambda s: isinstance(s, Skill)).all()
    assert t[t.condition == "KG"].pre_edit_skill.map(lambda s: isinstance(s, Skill)).all()
    assert t.preference.notna().all()
    assert [p for p in data.problems if p.kind != "no_log"] == []


def test_discarded_demonstrations_do_not_count(tmp_path):
    """n_demonstrations counts the demonstrations the learner used (SessionHistory: ended, with
    keyframes): not the discarded one, not the one in progress when the log ends."""
    log = pytest.importorskip("study.log")
    w = log.SessionWriter(tmp_path / "P09", background_flush=False)
    w.write(SessionRecord.of(event="start", participant="P09", protocol={}, protocol_path="x", protocol_sha256="0",
                             software={}, simulated=True,
                             assignment={"order": ["K", "G", "KG"], "order_index": 0, "tasks": ["platter", "pour", "box"],
                                         "method": "test"}))
    w.write(PhaseRecord.of(event="enter", phase="teaching", condition="K", position=1, task="platter"))
    kf = {"position": [0.4, 0, 0.2], "orientation": [1, 0, 0, 0], "hand": "open"}
    for ev, d in (("demonstration_started", 0), ("keyframe_recorded", 0), ("demonstration_discarded", 0),
                  ("demonstration_started", 1), ("keyframe_recorded", 1), ("keyframe_recorded", 1),
                  ("demonstration_ended", 1),
                  ("demonstration_started", 2), ("keyframe_recorded", 2), ("demonstration_ended", 2),
                  ("demonstration_started", 3), ("keyframe_recorded", 3)):
        msg = {"event": ev, "condition": "K", "task": "platter", "demonstration": d}
        if ev == "keyframe_recorded":
            msg.update(keyframe=kf, qpos=[0.0] * 6, hand="open")
        w.write(KinestheticRecord.of(**msg))
    w.close()
    r = load.load(tmp_path).table.set_index("condition")
    assert r.loc["K", "n_demonstrations"] == 2


def test_two_folders_logging_the_same_participant_are_kept_apart_and_reported(tmp_path):
    """A copied folder (or an id typed twice) used to merge silently: the paired tests took one
    person's row for both and Table I crashed on the duplicate index."""
    from analysis.load import complete_cases
    from analysis.tables import table1

    write_study(tmp_path, 3)
    shutil.copytree(tmp_path / "P01", tmp_path / "P01_backup")
    data = load.load(tmp_path)
    t = data.table
    assert t.groupby("participant").size().to_dict() == {"P01": 3, "P01_backup": 3, "P02": 3, "P03": 3}
    assert _kinds(data, "P01_backup") == {"duplicate_participant"}
    msg = next(str(p) for p in data.problems if p.kind == "duplicate_participant")
    assert "P01_backup/" in msg and "P01/" in msg and "Fix:" in msg
    assert len(complete_cases(t, "teaching_time_s", data.design.ids)) == 4
    assert len(table1(t, data.design)) == 4 + 3
