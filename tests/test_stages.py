"""The stage fold (study.log.stages via SessionHistory.stages): one fold that the replay and the
export both draw by, on a real log written by the study's writer and on odd records."""

from study.log import SessionHistory
from study.replay.fixtures import write_demo_session


def _msg(event: str, **kw) -> dict:
    return {"event": event, "t_mono": 0.0, "t_wall": 0.0, **kw}


def test_a_session_moves_through_practice_and_each_run(tmp_path):
    counts = write_demo_session(tmp_path, "P01", teaching_s=6.0)
    h = SessionHistory.read(counts.path.parent)
    stages = h.stages()
    assert len(stages) == len(h.records)
    keys = []
    for st in stages:
        if st is not None and (not keys or keys[-1] != st.key):
            keys.append(st.key)
    assert keys == ["practice", "1_K_platter", "2_G_pour", "3_KG_box"]
    first = next(st for st in stages if st is not None and st.key == "2_G_pour")
    assert (first.condition, first.position, first.task) == ("G", 2, "pour")
    # the records of one stage share one Stage object (a reader tells a new stage by identity)
    assert len({id(st) for st in stages if st is not None and st.key == "2_G_pour"}) == 1


def test_odd_records_keep_or_take_the_stage_they_name():
    start = ("/session", _msg("start", participant="P1", assignment={"order": ["K", "G"], "tasks": ["pour", "box"]}))
    h = SessionHistory.fold([
        start,
        ("/phase", _msg("enter", phase="introduction", condition=None, position=None, task=None)),
        ("/timer", _msg("tick", condition="G", elapsed_s=1.0, remaining_s=2.0)),      # G's first run, from the start
        ("/phase", _msg("enter", phase="teaching", condition="K", position=1, task="pour")),
        ("/experimenter", _msg("note", text="names no stage")),
        ("/phase", _msg("enter", phase="final_survey", condition=None, position=None, task=None)),
        ("/robot/state", {"condition": "K", "qpos": [0.0] * 6, "t_mono": 1.0, "t_wall": 1.0}),
    ])
    assert [st.key if st else None for st in h.stages()] == [None, None, "2_G_box", "1_K_pour", "1_K_pour",
                                                             "1_K_pour", "1_K_pour"]
