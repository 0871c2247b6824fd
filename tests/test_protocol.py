"""The study protocol: the paper's TOML, validation that names the line and field of every error."""

import re
from pathlib import Path

import pytest

from study import survey
from study.cli import main
from study.protocol import DEFAULT_PROTOCOL, ProtocolError, check_protocol, load_protocol
from study.protocol_lines import key_lines

GOOD = DEFAULT_PROTOCOL.read_text()


def test_paper_protocol():
    p = load_protocol()
    assert p.condition_ids == ("K", "G", "KG")
    assert [c.mode for c in p.conditions] == ["kinesthetic", "gui", "kgui"]
    assert p.tasks == ("platter", "pour", "box")
    assert p.practice_task == "practice"
    assert "range of demonstrations" in p.practice_instructions["kinesthetic"]
    assert "entire edge" in p.practice_instructions["gui"]
    assert (p.teaching_limit_s, p.warning_s) == (600, 540)
    assert p.surveys_after_condition == ("difficulty",)
    assert p.surveys_final == ("preference", "comments")
    final = {q.id: q for inst in p.instruments("final") for q in inst.questions}
    assert final["preference"].text == ("If you had to teach another task to the robot, which mode of "
                                        "teaching would you choose?")
    assert final["preference"].choices == ("K", "G", "KG")
    assert final["comments"].text.startswith("Based on your experience, comment on the pros and cons")
    assert len(p.sha256) == 64


def test_optional_instruments():
    assert survey.INSTRUMENTS["nasa_tlx"].optional and len(survey.INSTRUMENTS["nasa_tlx"].questions) == 6
    assert survey.INSTRUMENTS["sus"].optional and len(survey.INSTRUMENTS["sus"].questions) == 10
    assert survey.sus_score({f"sus_{i}": 3 for i in range(1, 11)}) == 50.0
    q = survey.INSTRUMENTS["difficulty"].questions[0]
    assert survey.validate_answer(q, "4") == 4 and survey.validate_answer(q, None) is None
    with pytest.raises(ValueError):
        survey.validate_answer(q, 8)
    for bad in ("inf", "-inf", "nan", "1e400", float("inf")):  # a clear message, not an OverflowError
        with pytest.raises(ValueError, match="expected a number from 1 to 7"):
            survey.validate_answer(q, bad)


def test_protocol_with_optional_instruments(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(GOOD.replace('after_condition = ["difficulty"]', 'after_condition = ["difficulty", "nasa_tlx", "sus"]'))
    p = load_protocol(f)
    assert [i.name for i in p.instruments("condition")] == ["difficulty", "nasa_tlx", "sus"]


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def test_every_error_named_with_line_and_field(tmp_path):
    bad = (GOOD.replace('mode = "gui"', 'mode = "guii"')
           .replace("warning_s = 540", "warning_s = 700")
           .replace('order = ["platter", "pour", "box"]', 'order = ["platter", "pour", "bx"]')
           .replace('final = ["preference", "comments"]', 'final = ["preference", "difficulty"]')
           .replace('id = "KG"', 'id = "K"'))
    bad += "\n[timing.extra]\nx = 1\n"
    f = tmp_path / "bad.toml"
    f.write_text(bad)
    issues = check_protocol(f)
    by_field = {i.field: i for i in issues}
    assert by_field["conditions[1].mode"].line == _line_of(bad, 'mode = "guii"')
    id_lines = [i for i, line in enumerate(bad.splitlines(), 1) if line == 'id = "K"']
    assert by_field["conditions[2].id"].line == id_lines[1]
    assert "duplicate" in by_field["conditions[2].id"].message
    assert by_field["timing.warning_s"].line == _line_of(bad, "warning_s = 700")
    assert by_field["tasks.order"].line == _line_of(bad, 'order = ["platter"')
    assert "bx" in by_field["tasks.order"].message
    assert by_field["surveys.final"].line == _line_of(bad, 'final = ["preference", "difficulty"]')
    assert "timing.extra" in by_field
    assert len(issues) >= 6
    with pytest.raises(ProtocolError) as e:
        load_protocol(f)
    assert len(e.value.issues) == len(issues)


def test_missing_fields_and_practice_instructions(tmp_path):
    text = GOOD.replace('kgui = """', 'kguix = """').replace('name = "kurenkov2015"\n', "")
    f = tmp_path / "p.toml"
    f.write_text(text)
    msgs = [str(i) for i in check_protocol(f)]
    assert any("study: missing required field 'name'" in m for m in msgs)
    assert any("practice.instructions.kguix" in m for m in msgs)
    assert any("no practice instructions for mode 'kgui'" in m for m in msgs)


def test_toml_syntax_error_has_line(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(GOOD.replace("tick_s = 1", "tick_s = = 1"))
    (issue,) = check_protocol(f)
    assert issue.line == _line_of(GOOD, "tick_s = 1")


def test_key_lines_array_tables():
    lines = key_lines(GOOD)
    assert lines[("conditions", 2, "mode")] == _line_of(GOOD, 'mode = "kgui"')
    assert lines[("practice", "instructions", "gui")] == _line_of(GOOD, 'gui = """')


def test_cli(tmp_path, capsys):
    assert main(["protocol", "check", str(DEFAULT_PROTOCOL)]) == 0
    assert "OK" in capsys.readouterr().out
    f = tmp_path / "bad.toml"
    f.write_text(GOOD.replace("teaching_limit_s = 600", 'teaching_limit_s = "ten"'))
    assert main(["protocol", "check", str(f)]) == 1
    err = capsys.readouterr().err
    assert f"bad.toml:line {_line_of(GOOD, 'teaching_limit_s = 600')}: timing.teaching_limit_s" in err
    assert main(["protocol", "check", str(tmp_path / "missing.toml")]) == 1


def test_timed_practice_is_refused_not_ignored(tmp_path):
    from study.protocol import ProtocolError, load_protocol

    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    text = (root / "protocols" / "kurenkov2015.toml").read_text().replace("timed = false", "timed = true")
    p = tmp_path / "timed.toml"
    p.write_text(text)
    try:
        load_protocol(p)
    except ProtocolError as e:
        assert "practice.timed" in str(e) and "not supported" in str(e)
    else:
        raise AssertionError("a timed practice must be refused, since the runner does not time it")


def test_description_of_a_task_not_taught_is_an_error(tmp_path):
    f = tmp_path / "typo.toml"
    f.write_text(GOOD.replace('platter = "Place the cup', 'plater = "Place the cup'))
    (issue,) = check_protocol(f)
    assert issue.field == "tasks.descriptions.plater" and issue.line == _line_of(f.read_text(), "plater = ")
    assert "not in tasks.order" in issue.message and "Fix:" in issue.message


def test_two_conditions_of_one_name_are_an_error(tmp_path):
    f = tmp_path / "same_names.toml"
    text = GOOD.replace('name = "GUI"', 'name = "Kinesthetic"', 1)
    assert text != GOOD
    f.write_text(text)
    (issue,) = check_protocol(f)
    assert issue.field == "conditions[1].name"
    assert "'Kinesthetic' is also the name of conditions[0] (id 'K')" in issue.message and "Fix:" in issue.message
    assert issue.line == [i for i, x in enumerate(text.splitlines(), 1) if x == 'name = "Kinesthetic"'][1]


def test_missing_fields_say_how_to_fix_them(tmp_path):
    f = tmp_path / "missing.toml"
    f.write_text(GOOD.replace('mode = "gui"\n', "").replace("[surveys]", "[survey]"))
    msgs = {i.field: i.message for i in check_protocol(f)}
    assert 'Fix: add mode = "kinesthetic"' in msgs["conditions[1]"] and "table number 2" in msgs["conditions[1]"]
    assert "Fix: add [surveys] with after_condition" in msgs["(top level)"]


PROTOCOLS = sorted((Path(__file__).resolve().parent.parent / "protocols").glob("*.toml"))


@pytest.mark.parametrize("path", PROTOCOLS, ids=lambda p: p.name)
def test_every_shipped_protocol_passes_and_names_todays_buttons(path):
    assert check_protocol(path) == []
    p = load_protocol(path)
    for c in p.conditions:  # the Studio front end's buttons are gone (issue 10)
        for retired in (r"\bRecord\b(?! keyframe)", r"\bpress Hand\b", r"\bNew\b(?! demonstration)",
                        r"\bpress Edit\b(?! the keyframes)"):
            assert not re.search(retired, c.instructions, re.I), (c.id, retired)
        if c.mode in ("kinesthetic", "kgui"):
            assert "New demonstration" in c.instructions and "Record keyframe" in c.instructions
        if c.mode == "gui":
            assert "Create keyframe" in c.instructions and "Preview" in c.instructions


def test_feedback_option(tmp_path):
    two = load_protocol(Path(DEFAULT_PROTOCOL).parent / "robustness-feedback.toml")
    assert {c.id: c.feedback for c in two.conditions} == {"G": "none", "GF": "robustness", "KG": "none",
                                                          "KGF": "robustness"}
    assert {c.feedback for c in load_protocol().conditions} == {"none"}  # the default
    bad = tmp_path / "bad.toml"
    bad.write_text(GOOD.replace('mode = "gui"', 'mode = "gui"\nfeedback = "live"', 1))
    (issue,) = check_protocol(bad)
    assert issue.field == "conditions[1].feedback" and "robustness" in issue.message and issue.line
    # recorded in the log through the protocol, and shown to the front end
    from study.log import read_session
    from study.runner import Next, Runner
    r = Runner(two, "P01", tmp_path / "s", preview="off", order=("GF", "G", "KG", "KGF"), background_flush=False)
    r.handle(Next())
    assert r.view()["feedback"] == "robustness"
    r.handle(Next())
    assert r.phase == "teaching" and r.view()["feedback"] == "robustness"
    r.close()
    (start,) = read_session(tmp_path / "s" / "P01").where("/session", event="start")
    assert start["protocol"]["conditions"][1]["feedback"] == "robustness"
