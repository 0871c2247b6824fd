"""SessionHistory: one fold of a session's records, on real logs written by the runner (complete,
resumed after a crash, salvaged after a cut), checked against what the session did."""

import shutil

import pytest

from study.log import SessionHistory, read_session, segment_paths
from study.log.records import SessionRecord
from study.recorded import recorded_design
from study.runner import (DemonstrationDiscarded, DemonstrationStarted, GuiCreate, GuiDelete, GuiMove, GuiResize,
                          KeyframeRecorded, Next, OpenEditor, Pause, Resume, Runner, SurveyAnswer)
from tests.test_runner import Clock, demo


def crash(runner, src_root, dst_root):
    """What a kill -9 leaves: the files as flushed, the writer never finished."""
    runner._writer.flush()
    shutil.copytree(src_root, dst_root)


def _through_k(r, clock):
    """Condition 1 (K): a practice demonstration, then three kept demonstrations and one discarded, a pause."""
    r.handle(Next())                      # introduction -> practice
    demo(r, clock)                        # practice demonstration 0
    r.handle(Next())                      # -> teaching
    demo(r, clock)                        # teaching demonstration 0
    r.handle(DemonstrationStarted())      # 1: discarded
    r.handle(KeyframeRecorded([0.4, 0, 0.2], [0, 1, 0, 0]))
    r.handle(DemonstrationDiscarded())
    clock.t += 20
    r.tick()
    r.handle(Pause("phone"))
    clock.t += 300                        # paused: not teaching time
    r.handle(Resume())
    demo(r, clock, 0.02)                  # 2
    demo(r, clock, -0.02)                 # 3


def run_session(root, participant="P01"):
    clock = Clock()
    r = Runner(None, participant, root, clock=clock, preview="off", order=("K", "G", "KG"))
    _through_k(r, clock)
    r.handle(Next())                      # -> survey
    r.handle(SurveyAnswer("difficulty", 3))
    r.handle(Next())                      # -> practice G
    r.handle(Next())                      # -> teaching G
    r.handle(GuiCreate())
    r.handle(GuiResize([0.1, 0.1, 0.02]))
    r.handle(GuiCreate())
    r.handle(GuiMove([0.5, 0.1, 0.2]))
    r.handle(GuiDelete())
    clock.t += 30
    r.tick()
    r.handle(Next())
    r.handle(SurveyAnswer("difficulty", 6))
    r.handle(Next())                      # -> practice KG
    r.handle(Next())                      # -> teaching KG
    demo(r, clock)
    demo(r, clock, 0.03)
    r.handle(OpenEditor())
    r.handle(GuiMove([0.45, 0.0, 0.2], index=0))
    r.handle(Next())
    r.handle(SurveyAnswer("difficulty", 2))
    r.handle(Next())                      # -> final survey
    r.handle(SurveyAnswer("preference", "KG"))
    r.handle(Next())
    assert r.done
    return r


def test_complete_session(tmp_path):
    r = run_session(tmp_path)
    h = SessionHistory.read(tmp_path / "P01")
    assert h.participant == "P01" and h.order == ("K", "G", "KG") and h.done and h.completed
    design = recorded_design(h)  # the log reads the start record raw; the caller builds the design
    assert design.protocol is not None and design.protocol.condition_ids == ("K", "G", "KG")
    assert design.protocol.teaching_limit_s == r.protocol.teaching_limit_s and h.simulated is False
    assert design.assignment == r.assignment and design.protocol_error == design.assignment_error == ""
    assert [c.condition for c in h.conditions] == ["K", "G", "KG"]
    assert [c.mode for c in h.conditions] == ["kinesthetic", "gui", "kgui"]
    k, g, kg = h.conditions
    # K: practice and teaching count demonstrations separately
    assert len(k.practice.completed_demonstrations) == 1 and k.practice.demonstrations[0].index == 0
    assert [d.status for d in k.teaching.demonstrations] == ["ended", "discarded", "ended", "ended"]
    assert [d.index for d in k.teaching.demonstrations] == [0, 1, 2, 3]  # never reused
    assert len(k.demonstrations) == 3 and k.teaching.keyframes == 10
    assert k.teaching.demonstrations[0].keyframes[0]["hand"] == "closed"
    # the pause is not teaching time; the exit's figure is what the runner computed
    (p,) = k.teaching.pauses
    assert p.t_resumed - p.t_paused == pytest.approx(300)
    assert not k.teaching.paused and not k.locked
    exits = {m["position"]: m for m in read_session(tmp_path / "P01").where("/phase", event="exit", phase="teaching")}
    assert [c.teaching_time_s for c in h.conditions] == [exits[i]["teaching_time_s"] for i in (1, 2, 3)]
    assert k.teaching_time_s == pytest.approx(k.teaching.t_exit - k.teaching.t_enter - 300)
    assert k.final_skill is not None and k.final_skill.load().content_hash() == k.final_skill.skill_hash
    # G: GUI edits, final skill with one c-keyframe left
    assert [e.event for e in g.teaching.gui_edits] == ["created", "resized", "created", "moved", "deleted"]
    assert len(g.final_skill.skill["keyframes"]) == 1 and g.pre_edit_skill is None
    # KG: the pre-edit skill is the learned one, the final one is edited
    assert kg.teaching.editor_opened and kg.teaching.edited
    assert kg.pre_edit_skill.skill_hash != kg.final_skill.skill_hash
    assert [c.survey.answer("difficulty") for c in h.conditions] == [3, 6, 2]
    assert h.final_survey.answer("preference") == "KG"
    assert h.final_survey.by_instrument["preference"] == {"preference": "KG"}
    assert not h.resumes and not h.salvaged and h.end is not None
    # the records, typed, in log order; the timeline in clock order
    assert isinstance(h.records[0], SessionRecord) and h.records[0].event == "start"
    t = [x.t_mono for x in h.timeline()]
    assert t == sorted(t) and len(h.timeline()) == len(h.records)


def test_resumed_session_matches_what_the_runner_restored(tmp_path):
    clock = Clock()
    r = Runner(None, "P01", tmp_path / "a", clock=clock, preview="off", order=("K", "G", "KG"))
    _through_k(r, clock)
    r.handle(DemonstrationStarted())      # 4: in progress at the crash
    r.handle(KeyframeRecorded([0.4, 0, 0.2], [0, 1, 0, 0]))
    clock.t += 40
    r.tick()
    crash(r, tmp_path / "a", tmp_path / "b")
    before = SessionHistory.read(tmp_path / "b" / "P01")
    k = before.condition("K")
    assert k.teaching.current is not None and k.teaching.current.index == 4
    assert before.last_phase.phase == "teaching" and ("teaching", 1) not in before.exited
    assert before.salvaged  # no footer: the writer never finished
    spent = k.teaching.time_spent(recorded_design(before).protocol.teaching_limit_s)

    clock2 = Clock()
    r2 = Runner(None, "P01", tmp_path / "b", resume=True, clock=clock2, preview="off")
    assert r2.elapsed() == pytest.approx(spent)
    assert r2.skill.content_hash() == k.teaching.skill.skill_hash
    assert r2.view()["demonstrations"] == len(k.demonstrations) == 3
    demo(r2, clock2)                      # 5: the lost 4 is not reused
    r2.handle(Next())
    r2.close()
    r.close()
    h = SessionHistory.read(tmp_path / "b" / "P01")
    assert len(h.segments) == 2 and not h.segments[0].ok and h.segments[1].ok
    (res,) = h.resumes
    assert res.segment == 1 and res.gap["teaching_time_s"] == pytest.approx(spent)
    assert res.gap["demonstrations"] == 3 and res.gap["demonstration_in_progress_lost"]
    k = h.condition("K")
    assert [d.index for d in k.teaching.demonstrations] == [0, 1, 2, 3, 4, 5]
    assert [d.status for d in k.teaching.demonstrations] == ["ended", "discarded", "ended", "ended", "lost", "ended"]
    assert k.teaching.resumed and k.teaching.exited and len(k.demonstrations) == 4
    assert k.teaching_time_s >= spent


def test_resumed_practice_restarts(tmp_path):
    clock = Clock()
    r = Runner(None, "P01", tmp_path / "a", clock=clock, preview="off", order=("K", "G", "KG"))
    r.handle(Next())
    demo(r, clock)
    crash(r, tmp_path / "a", tmp_path / "b")
    r2 = Runner(None, "P01", tmp_path / "b", resume=True, clock=Clock(), preview="off")
    assert r2.phase == "practice"
    demo(r2, clock)
    r2.close()
    r.close()
    k = SessionHistory.read(tmp_path / "b" / "P01").condition(1)
    assert [d.index for d in k.practice.demonstrations] == [0]      # the restarted practice counts from 0
    assert [d.index for d in k.practice.earlier_attempts[0].demonstrations] == [0]
    assert not k.teaching.entered


def test_salvaged_cut_log_reads_a_prefix(tmp_path):
    run_session(tmp_path)
    src = segment_paths(tmp_path / "P01")[0]
    data = src.read_bytes()
    full = SessionHistory.read(src)
    for frac in (0.3, 0.6, 0.9):
        f = tmp_path / f"cut{frac}.mcap"
        f.write_bytes(data[:int(len(data) * frac)])
        h = SessionHistory.read(f)
        assert h.salvaged and h.participant == "P01" and h.order == ("K", "G", "KG")
        assert len(h.records) <= len(full.records)
        # complete once the 'done' phase was entered, even if the cut lost the final 'end' record
        reached_done = h.last_phase is not None and h.last_phase.phase == "done"
        assert h.completed == (reached_done or len(h.records) == len(full.records))
        assert frac > 0.5 or len(h.records) < len(full.records)
        assert h.records == full.records[:len(h.records)]
        assert h.last_phase is not None


def test_fold_tolerates_odd_messages():
    h = SessionHistory.fold([
        ("/session", {"event": "start", "participant": "X", "t_mono": 0, "t_wall": 1.0,
                      "assignment": {"order": ["A", "B"], "tasks": ["pour", "box"]}}),
        ("/phase", {"event": "enter", "phase": "teaching", "condition": "A", "position": "one", "task": "pour"}),
        ("/teach/kinesthetic", {"event": "keyframe_recorded", "condition": "A", "keyframe": [1, 2]}),
        ("/survey", {"instrument": "nasa_tlx", "condition": "B", "question_id": "effort", "answer": 60}),
        ("/future/channel", {"x": 1}),
    ])
    assert h.order == ("A", "B") and recorded_design(h).protocol is None
    assert any("position" in p for p in h.problems)
    assert h.condition("B").survey.by_instrument == {"nasa_tlx": {"effort": 60}}
    assert h.records[-1].channel_name == "/future/channel"


def test_read_ends_reads_o1_records(tmp_path):
    run_session(tmp_path, "P01")
    clock = Clock()
    r = Runner(None, "P02", tmp_path, clock=clock, preview="off", order=("G", "KG", "K"))
    from study.runner import RobotState
    r.handle(Next())
    for i in range(3000):                 # a long session: thousands of records
        clock.t += 1 / 30
        r.handle(RobotState([0.01 * (i % 7)] * 6, "open"))
    r.handle(Next())
    r.close()                             # withdrawn: never reached done
    short, long_ = SessionHistory.read_ends(tmp_path / "P01"), SessionHistory.read_ends(tmp_path / "P02")
    assert short.completed and short.order == ("K", "G", "KG") and short.participant == "P01"
    assert not long_.completed and long_.order == ("G", "KG", "K")
    assert len(SessionHistory.read(tmp_path / "P02").records) > 3000
    assert long_.records_read <= short.records_read + 2 < 20


def test_resume_state_helpers(tmp_path):
    clock = Clock()
    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("K", "G", "KG"))
    _through_k(r, clock)
    skill = r.skill
    demos = r.view()["demonstration_keyframes"]
    r.close()
    run = SessionHistory.read(tmp_path / "P01").condition(1).teaching
    assert run.loadable_skill().content_hash() == skill.content_hash()
    assert [[k["position"] for k in d] for d in run.kept_keyframes] == [[k["position"] for k in d] for d in demos]
    assert run.next_demonstration_index == 4 and run.hand == "open" and not run.paused and not run.warned


def test_agrees_with_the_analysis_loader_where_it_reads_the_same_thing(tmp_path):
    """The analysis' former decoder (analysis.load) and SessionHistory on the same log: teaching time,
    lock, difficulty, preference, order and final skill. (Demonstration and GUI-edit counts are not
    compared: analysis.load keys demonstrations by condition and index, mixing a condition's practice
    with its teaching, which number separately; SessionHistory counts the teaching run's.)"""
    from analysis.load import load_sessions

    run_session(tmp_path)
    h = SessionHistory.read(tmp_path / "P01")
    table = load_sessions(tmp_path).table.set_index("condition")
    for c in h.conditions:
        row = table.loc[c.condition]
        assert row["position"] == c.position and row["task"] == c.task and row["order"] == "-".join(h.order)
        assert row["teaching_time_s"] == pytest.approx(c.teaching_time_s) and bool(row["locked"]) == c.locked
        assert row["difficulty"] == c.survey.answer("difficulty")
        assert row["skill_hash"] == c.final_skill.skill_hash
        assert row["preference"] == h.final_survey.answer("preference")


def test_undo_snapshots_are_marked():
    skill = {"name": "s", "task": "pour", "keyframes": []}
    h = SessionHistory.fold([
        ("/session", {"event": "start", "participant": "X", "t_mono": 0.0, "t_wall": 1.0,
                      "assignment": {"order": ["G"], "tasks": ["pour"]}}),
        ("/phase", {"event": "enter", "phase": "teaching", "condition": "G", "position": 1, "task": "pour",
                    "t_mono": 1.0}),
        ("/skill", {"reason": "edit", "condition": "G", "position": 1, "task": "pour", "skill": skill,
                    "skill_hash": "a", "t_mono": 2.0}),
        ("/teach/gui", {"event": "undo", "condition": "G", "task": "pour", "index": None, "skill": skill,
                        "t_mono": 3.0}),
    ])
    snaps = h.condition(1).teaching.skills
    assert [(s.reason, s.undo, s.skill_hash) for s in snaps] == [("edit", False, "a"), ("edit", True, None)]
    assert [e.event for e in h.condition(1).teaching.gui_edits] == ["undo"]


@pytest.mark.parametrize("assignment", [
    {"order": ["G", "K"], "tasks": ["pour"]},                                              # fewer tasks than runs
    {"order": ["K", "G"], "tasks": ["pour", "box", "pour", "box"], "task_assignment": "crossed",
     "task_order": ["pour", "box"], "runs": [["K", "pour"], ["K", "box"], ["G", "pour"], ["G", "box"]]},
    {"order": ["K", "G"], "tasks": ["box", "pour"], "task_assignment": "latin", "task_order": ["box", "pour"]},
])
def test_the_log_reads_the_runs_of_a_raw_assignment_as_the_study_design_does(assignment):
    from study.counterbalance import Assignment
    from study.log.history import recorded_runs

    assert recorded_runs(assignment) == list(Assignment.from_dict(assignment).runs)
    h = SessionHistory.fold([("/session", {"event": "start", "participant": "X", "t_mono": 0, "t_wall": 1.0,
                                           "assignment": assignment})])
    assert [(c.condition, c.task) for c in h.conditions] == recorded_runs(assignment)


def test_an_unreadable_assignment_is_a_problem_not_an_exception():
    h = SessionHistory.fold([("/session", {"event": "start", "participant": "X", "t_mono": 0, "t_wall": 1.0,
                                           "assignment": {"tasks": ["pour"]}})])
    assert h.assignment_record is None and h.order == () and any("assignment unreadable" in p for p in h.problems)
    assert recorded_design(h).assignment is None
