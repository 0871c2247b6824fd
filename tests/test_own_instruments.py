"""A protocol's own questionnaires ([[instruments]]) and demographics (surveys.before): parsing,
errors that name file, field and fix, the runner asking them (terminal), the log and a resume."""

from pathlib import Path

import pytest

from study import survey
from study.log import SessionHistory, read_session
from study.protocol import DEFAULT_PROTOCOL, ProtocolError, load_protocol, parse_protocol
from study.runner import Next, Runner, SurveyAnswer

ROOT = Path(__file__).resolve().parent.parent
OWN = ROOT / "protocols" / "own-questionnaire.toml"
GOOD = OWN.read_text()


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_the_example_protocol_parses_into_instruments():
    p = load_protocol(OWN)
    assert p.surveys_before == ("demographics",)
    assert p.surveys_after_condition == ("difficulty", "trust")
    demo = p.own_instruments["demographics"]
    assert [(q.id, q.kind) for q in demo.questions] == [("age", "number"), ("gender", "choice"),
                                                        ("robot_experience", "likert")]
    assert demo.questions[0].minimum == 16 and demo.questions[0].maximum == 100
    assert demo.questions[1].choices[-1] == "prefer not to say"
    trust = p.own_instruments["trust"]
    assert [q.reverse for q in trust.questions] == [False, False, True, False]
    assert {(q.low, q.high) for q in trust.questions} == {(1, 7)}
    assert [i.name for i in p.instruments("before")] == ["demographics"]
    (pref,) = [q for i in p.instruments("final") for q in i.questions if q.id == "preference"]
    assert pref.text.startswith("If you had to teach the robot another task tomorrow")


def test_scale_score_reverses_reverse_items():
    trust = load_protocol(OWN).own_instruments["trust"]
    a = {"trust_works": 7, "trust_new_places": 5, "trust_check": 2, "trust_understood": 6}
    assert survey.scale_score(trust, a) == pytest.approx((7 + 5 + (8 - 2) + 6) / 4)
    assert survey.scale_score(trust, {**a, "trust_check": None}) is None


def test_number_answers_are_checked():
    q = load_protocol(OWN).own_instruments["demographics"].questions[0]
    assert survey.validate_answer(q, "34") == 34 and survey.validate_answer(q, 34.5) == 34.5
    for bad in ("old", 12, 101, "nan", True):
        with pytest.raises(ValueError, match="expected a number from 16 to 100"):
            survey.validate_answer(q, bad)


def test_the_preference_words_follow_the_conditions_modes(tmp_path):
    paper = load_protocol()
    (pref,) = [q for i in paper.instruments("final") for q in i.questions if q.id == "preference"]
    assert pref.text == survey.PREFERENCE_QUESTION  # the paper's protocol keeps today's words
    shared = load_protocol(ROOT / "protocols" / "robustness-feedback.toml")  # G and GF are both gui
    texts = [q.text for i in shared.instruments("final") + shared.instruments("condition") for q in i.questions]
    assert texts and not any("mode of teaching" in t for t in texts)
    f = tmp_path / "p.toml"
    f.write_text(DEFAULT_PROTOCOL.read_text().replace(
        '[surveys]\n', '[surveys]\nwording = { preference = "Which one would you pick?" }\n'))
    (pref,) = [q for i in load_protocol(f).instruments("final") for q in i.questions if q.id == "preference"]
    assert pref.text == "Which one would you pick?"


def _errors(text: str) -> list[str]:
    proto, issues = parse_protocol(text, "p.toml")
    assert proto is None
    return [str(i) for i in issues]


def _line(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


@pytest.mark.parametrize("old, new, field, words", [
    ('kind = "number"', 'kind = "slider"', "instruments[0].items[0].kind", "Fix: use one of likert, choice"),
    ("points = 5", "points = 40", "instruments[0].items[2].points", "2 to 11"),
    ('options = ["woman", "man", "non-binary", "prefer not to say"]', 'options = ["woman"]',
     "instruments[0].items[1].options", "two or more"),
    ('anchors = ["none", "a lot"]', 'anchors = ["none"]', "instruments[0].items[2].anchors", "two texts"),
    ("min = 16", "min = 16\npoints = 3", "instruments[0].items[0].points", "points is for likert items"),
    ('id = "trust_check"', 'id = "trust_works"', "instruments[1].items[2].id", "own id"),
    ('id = "trust"\n', 'id = "difficulty"\n', "instruments[1].id", "built-in instrument"),
    ('id = "trust"\n', 'id = "teaching_time_s"\n', "instruments[1].id", "column of the analysis"),
    ('before = ["demographics"]', 'before = ["demographic"]', "surveys.before", "unknown instrument 'demographic'"),
    ('before = ["demographics"]', 'before = ["difficulty"]', "surveys.before", "built-in condition instrument"),
    ('final = ["preference", "comments"]', 'final = ["preference", "comments", "trust"]', "surveys.final",
     "asked in surveys.after_condition already"),
    ('wording]\npreference', 'wording]\nsus', "surveys.wording.sus", "cannot word 'sus'"),
    ('id = "age"', 'id = "difficulty"', "instruments[0].items[0].id", "built-in question"),
])
def test_each_error_names_line_field_and_fix(old, new, field, words):
    assert old in GOOD
    bad = GOOD.replace(old, new, 1)
    errs = _errors(bad)
    hit = [e for e in errs if f": {field}: " in e and words in e]
    assert hit, errs
    assert "Fix:" in hit[0]
    assert hit[0].startswith("line ")


def test_a_likert_instrument_needs_one_scale_and_to_be_asked():
    bad = GOOD.replace("points = 7\n", "points = 5\n", 1)
    assert any("instruments[1].items: its Likert items have different scales (1-5, 1-7)" in e for e in _errors(bad))
    unused = GOOD.replace('after_condition = ["difficulty", "trust"]', 'after_condition = ["difficulty"]')
    assert any("'trust' is defined but asked in no survey" in e for e in _errors(unused))


def test_load_protocol_error_names_the_file(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(GOOD.replace('kind = "choice"', 'kind = "radio"'))
    with pytest.raises(ProtocolError) as e:
        load_protocol(f)
    assert "mine.toml:line" in str(e.value) and "instruments[0].items[1].kind" in str(e.value)


def _session(tmp_path, clock, stop_in_before=False):
    p = load_protocol(OWN)
    r = Runner(p, "P01", tmp_path, clock=clock, preview="off", order=("K", "G"))
    r.handle(Next())
    assert r.phase == "before_survey"
    v = r.view()
    assert [q["id"] for q in v["questions"]] == ["age", "gender", "robot_experience"]
    assert v["questions"][0]["kind"] == "number" and v["questions"][0]["maximum"] == 100
    r.handle(SurveyAnswer("age", "31"))
    r.handle(SurveyAnswer("gender", "prefer not to say"))
    return p, r


def test_runner_asks_the_before_survey_and_a_resume_keeps_its_answers(tmp_path):
    clock = Clock()
    p, r = _session(tmp_path, clock)
    r.close()  # the tab is closed, the session interrupted mid-survey
    r2 = Runner(None, "P01", tmp_path, resume=True, clock=clock, preview="off")
    assert r2.phase == "before_survey"
    assert r2.view()["answers"] == {"age": 31, "gender": "prefer not to say"}
    r2.handle(SurveyAnswer("robot_experience", 2))
    r2.handle(Next())
    assert r2.phase == "practice" and r2.step.condition == "K"
    r2.close()
    h = SessionHistory.read(tmp_path / "P01")
    assert h.before_survey.by_instrument == {"demographics": {"age": 31, "gender": "prefer not to say",
                                                              "robot_experience": 2}}
    assert not h.final_survey.records
    log = read_session(tmp_path / "P01")
    recs = log.where("/survey", instrument="demographics")
    assert {m["phase"] for m in recs} == {"before_survey"} and {m["condition"] for m in recs} == {None}


def test_terminal_answers_own_instruments_through_a_whole_session(tmp_path):
    from study.terminal import run_terminal

    clock = Clock()
    r = Runner(load_protocol(OWN), "T01", tmp_path, clock=clock, preview="off", order=("G", "K"))
    trust = ["a trust_works 6", "a trust_new_places 5", "a trust_check 2", "a trust_understood 6"]
    script = iter(["n", "a age 200", "a age 40", "a gender woman", "a robot_experience 4", "n",
                   "n", "new", "s", "n", "a difficulty 3", *trust, "n",
                   "n", "demo", "k 0.4 0 0.2", "end", "n", "a difficulty 2", "a trust_check 7", "n",
                   "a preference K", "n"])
    out = []
    assert run_terminal(r, input_fn=lambda prompt: next(script), print_fn=lambda *a: out.append(" ".join(map(str, a))),
                        tick_interval=0.01) == 0
    text = "\n".join(out)
    assert "[a number, 16-100]" in text and "expected a number from 16 to 100" in text
    h = SessionHistory.read(tmp_path / "T01")
    assert h.before_survey.by_instrument["demographics"] == {"age": 40, "gender": "woman", "robot_experience": 4}
    assert h.condition("G").survey.by_instrument["trust"] == {"trust_works": 6, "trust_new_places": 5,
                                                              "trust_check": 2, "trust_understood": 6}
    # unanswered items of the second survey are logged as blanks, never dropped
    assert h.condition("K").survey.by_instrument["trust"] == {"trust_check": 7, "trust_works": None,
                                                              "trust_new_places": None, "trust_understood": None}


def test_surveys_are_paged_to_fit_the_panel():
    """The page's survey pages (study.teach.surveys.pages_of, heights measured in chromium): the
    paper's surveys on one page as before; the example's five questions 3 + 2; NASA-TLX + SUS in
    pages that each fit beside the page buttons."""
    from study.teach.surveys import PAGE_PX, block_height, pages_of

    paper = load_protocol()
    for scope in ("condition", "final"):
        qs = [q.to_dict() for i in paper.instruments(scope) for q in i.questions]
        assert pages_of(qs) == [list(range(len(qs)))]
    own = load_protocol(OWN)
    assert pages_of([q.to_dict() for i in own.instruments("condition") for q in i.questions]) == [[0, 1, 2], [3, 4]]
    assert len(pages_of([q.to_dict() for i in own.instruments("before") for q in i.questions])) == 1
    qs = [q.to_dict() for n in ("difficulty", "nasa_tlx", "sus") for q in survey.INSTRUMENTS[n].questions]
    pages = pages_of(qs)
    assert sorted(i for pg in pages for i in pg) == list(range(len(qs)))
    assert all(sum(block_height(qs[i]) for i in pg) <= PAGE_PX for pg in pages)
