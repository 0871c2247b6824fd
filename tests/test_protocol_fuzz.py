"""Bounded fuzzing of `study protocol check` (issue 15): no input gives a traceback, and every
protocol the check accepts runs a simulated participant to the end. Fixed seeds (derandomize)."""

from __future__ import annotations

import math
import tomllib

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from study.log import read_session
from study.protocol import DEFAULT_PROTOCOL, Protocol, check_protocol, load_protocol, parse_protocol
from study.simulated import simulate_participant
from tests.protocol_strategies import mutated_protocols, protocol_toml

FUZZ = settings(derandomize=True, deadline=None, max_examples=60, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
GOOD = DEFAULT_PROTOCOL.read_text()


def says_the_fix(issue) -> bool:
    """Every issue says how to fix it ([analysis] is checked by study.analysis_plan, its own wording)."""
    return "Fix" in issue.message or issue.field.startswith("analysis")


def runs_to_the_end(protocol: Protocol, root) -> None:
    r = simulate_participant("S01", 0, str(root), 0, protocol=protocol, preview=False)
    assert r.done
    log = read_session(root / "S01")
    assert log.complete and log.where("/phase", event="enter", phase="done")


def test_the_writer_round_trips_a_valid_protocol():
    d = tomllib.loads(GOOD)
    assert tomllib.loads(protocol_toml(d)) == d


@FUZZ
@given(st.binary(max_size=300))
def test_any_bytes_give_issues_not_tracebacks(tmp_path_factory, data):
    f = tmp_path_factory.mktemp("p") / "p.toml"
    f.write_bytes(data)
    issues = check_protocol(f)
    assert issues and all(says_the_fix(i) for i in issues), issues


KEY_LINES = [i for i, line in enumerate(GOOD.splitlines()) if "=" in line and not line.lstrip().startswith("#")]
RAN: set[str] = set()  # protocols already run to the end (a mutation can give the same text twice)


@settings(FUZZ, max_examples=30)
@given(st.sampled_from(KEY_LINES), st.sampled_from(
    ["nan", "inf", "-1", "0", "1e400", "9" * 5000, "[" * 2000 + "]" * 2000, '""', "true", "{}", "[]", '"\\xff"',
     "1e-9", '"K"', "'../x'", "[[conditions]]", "[timing]"]))
def test_a_broken_line_gives_issues_not_tracebacks(tmp_path_factory, line, value):
    lines = GOOD.splitlines()
    k = lines[line]
    lines[line] = (k.split("=")[0] + "= " + value) if "=" in k else value
    f = tmp_path_factory.mktemp("p") / "p.toml"
    f.write_text("\n".join(lines))
    issues = check_protocol(f)
    assert all(says_the_fix(i) for i in issues), issues
    if not issues and f.read_text() not in RAN:  # accepted: it must run
        RAN.add(f.read_text())
        runs_to_the_end(load_protocol(f), tmp_path_factory.mktemp("run"))


@FUZZ
@given(mutated_protocols())
def test_nasty_fields_are_refused_or_run(tmp_path_factory, d):
    try:
        text = protocol_toml(d)
    except TypeError:
        return
    proto, issues = parse_protocol(text, "fuzz.toml")
    assert (proto is None) == bool(issues)
    for i in issues:  # each names the field and says how to fix it
        assert i.field and says_the_fix(i), i
    if proto is not None:
        assert math.isfinite(proto.teaching_limit_s) and 0 < proto.warning_s < proto.teaching_limit_s
        assert proto.tick_s >= 0.1 and all(c.id for c in proto.conditions)
        runs_to_the_end(proto, tmp_path_factory.mktemp("run"))


def test_issue_15_reproducers_through_the_cli(tmp_path, capsys):
    from study.cli import main

    cases = {
        "teaching_limit_s = 600": ["teaching_limit_s = nan", "teaching_limit_s = inf", "teaching_limit_s = -5",
                                   "teaching_limit_s = 1e400", "teaching_limit_s = " + "9" * 400],
        "warning_s = 540": ["warning_s = nan", "warning_s = 600", "warning_s = 700"],
        "tick_s = 1": ["tick_s = 1e-6", "tick_s = 0", "tick_s = 60"],
        'id = "K"': ['id = ""', 'id = "../K"', 'id = "K K"', 'id = "g"'],
    }
    for old, news in cases.items():
        for new in news:
            f = tmp_path / "p.toml"
            f.write_text(GOOD.replace(old, new, 1))
            assert main(["protocol", "check", str(f)]) == 1, new
            err = capsys.readouterr().err
            assert str(f) in err and "Traceback" not in err and "Fix" in err, (new, err)
            assert main(["simulate", "--protocol", str(f), "--participants", "1", "--out",
                         str(tmp_path / "out"), "--no-preview"]) == 2, new
            err = capsys.readouterr().err
            assert str(f) in err and not (tmp_path / "out").exists(), (new, err)
    f = tmp_path / "bad.toml"
    f.write_bytes(b"\xff\xfe{")
    assert main(["protocol", "check", str(f)]) == 1
    err = capsys.readouterr().err
    assert "UTF-8" in err and str(f) in err
    f.write_text("x = " + "[" * 1000 + "]" * 1000)
    assert main(["protocol", "check", str(f)]) == 1
    assert "nested too deeply" in capsys.readouterr().err
