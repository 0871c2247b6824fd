"""The protocol's [analysis] table: parsed, validated with line numbers, used for roles."""

from __future__ import annotations

from pathlib import Path

from study.analysis_plan import AnalysisPlan
from study.protocol import DEFAULT_PROTOCOL, load_protocol, parse_protocol

PAPER = Path(DEFAULT_PROTOCOL).read_text()


def test_the_papers_protocol_declares_chi_square_and_friedman():
    proto = load_protocol()
    plan = AnalysisPlan.from_protocol(proto.raw, 3)
    assert plan.declared and plan.alpha == 0.05 and plan.profile == "kurenkov2015"
    assert plan.for_measure("preference").test == "chisquare"
    assert "the paper's test" in plan.for_measure("preference").rationale
    for m in ("teaching_time_s", "difficulty", "env_successes"):
        assert plan.for_measure(m).test == "friedman"
        assert "our choice" in plan.for_measure(m).rationale
    assert plan.role("teaching_time_s", "friedman") == "primary"
    assert plan.role("teaching_time_s", "anova_rm") == "secondary"
    assert plan.role("n_gui_edits", "friedman") == "exploratory"


def _issues(text):
    return [str(i) for i in parse_protocol(text)[1]]


def test_bad_plans_are_refused_with_the_line_and_the_fix():
    bad = PAPER.replace('teaching_time_s = "friedman"', 'teaching_time_s = "wilcoxon"')
    assert any("analysis.primary.teaching_time_s" in i and "use friedman or anova_rm" in i
               for i in _issues(bad))
    bad = PAPER.replace("alpha = 0.05", "alpha = 1.5")
    assert any(i.startswith("line ") and "analysis.alpha" in i for i in _issues(bad))
    bad = PAPER.replace('difficulty = "friedman"', 'tlx_overall = "friedman"')
    assert any("unknown measure 'tlx_overall'" in i for i in _issues(bad))   # TLX not collected
    bad = PAPER.replace('preference = "chisquare"', 'preference = "friedman"')
    assert any("does not test preference" in i for i in _issues(bad))
    bad = PAPER.replace('env_successes = "friedman"', 'env_successes = "bogus"')
    assert any("unknown test 'bogus'" in i for i in _issues(bad))
    bad = PAPER + "\n[analysis.measures]\nnot_planned = { alpha = 0.01 }\n"
    assert any("not in [analysis.primary]" in i for i in _issues(bad))


def test_a_protocol_without_a_plan_gets_the_labelled_default():
    start = PAPER.index("[analysis]")
    proto, issues = parse_protocol(PAPER[:start])
    assert not issues
    plan = AnalysisPlan.from_protocol(proto.raw, 3, ["teaching_time_s", "preference"])
    assert not plan.declared
    assert plan.for_measure("teaching_time_s").test == "friedman"
    assert plan.for_measure("preference").test == "chisquare"
    two = AnalysisPlan.default(2, ["teaching_time_s"])
    assert two.for_measure("teaching_time_s").test == "wilcoxon"
