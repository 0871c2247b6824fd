"""The pour rule comes from the protocol (`[analysis] pour_fraction`, issue 21): it reaches the
physics verdict of `study evaluate`, the report's evaluation and the preview; bad values are
named with their field."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ckf.environments import Environment
from ckf.goals import check_params
from ckf.planning import skill_from_natural
from ckf.robustness import evaluate
from ckf.skill import Skill
from study import analysis_plan
from study.protocol import DEFAULT_PROTOCOL, load_protocol

ROOT = Path(__file__).resolve().parent.parent


def _spilling_pour() -> Skill:
    """The natural pour without its upright keyframe over the bowl: it tips on the way and spills."""
    k = skill_from_natural("pour").keyframes
    return Skill("spill", "pour", tuple(k[:3] + k[4:]))


def test_the_protocol_names_the_fraction_the_physics_verdict_needs():
    assert analysis_plan.goal_params(load_protocol(DEFAULT_PROTOCOL).raw) == {"pour_fraction": 0.7}
    empty = Environment("empty", "pour", ())
    need = {}
    for f in (0.7, 0.25):
        r = evaluate(_spilling_pour(), "pour", [empty], n_jobs=1, measure="physics", goal_params={"pour_fraction": f})
        row = r.results[0]
        assert row.success and not row.physics_done
        need[f] = row.physics_reason
    assert "; 17 needed)" in need[0.7]
    assert "; 6 needed)" in need[0.25]


@pytest.mark.parametrize("value", [0, 1.5, "most", True])
def test_a_bad_pour_fraction_is_named(value):
    issues = analysis_plan.problems({"pour_fraction": value}, 3, ())
    assert [p for p, _ in issues] == [("analysis", "pour_fraction")]
    with pytest.raises(ValueError, match="pour_fraction"):
        check_params({"pour_fraction": value})


def test_study_evaluate_reads_the_fraction_from_the_protocol(tmp_path):
    text = DEFAULT_PROTOCOL.read_text().replace("pour_fraction = 0.7", "pour_fraction = 2")
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    skill = tmp_path / "s.json"
    skill_from_natural("pour").save(skill)
    r = subprocess.run([sys.executable, "-m", "study.cli", "evaluate", str(skill), "--protocol", str(bad),
                        "--no-progress"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "pour_fraction" in r.stderr, r.stderr


def test_the_report_plan_carries_the_fraction():
    raw = json.loads(json.dumps(load_protocol(DEFAULT_PROTOCOL).raw))
    plan = analysis_plan.AnalysisPlan.from_protocol(raw, 3, ("env_successes",))
    assert plan.goal_params == {"pour_fraction": 0.7}
    raw["analysis"].pop("pour_fraction")
    assert analysis_plan.AnalysisPlan.from_protocol(raw, 3, ("env_successes",)).goal_params == {}
