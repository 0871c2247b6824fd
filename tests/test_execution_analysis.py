"""analysis.execution (issue 21): planning vs physics task success across skills, Spearman
with its interval, the kinematic check's agreement; the protocol names the task measure."""

import math

import numpy as np
import pandas as pd
from scipy import stats

from analysis import execution
from study.analysis_plan import AnalysisPlan, problems


def _rows(counts):
    """env rows for skills with (planned, physics, kinematic) counts out of 15."""
    rows = []
    for i, (pl, ph, kin) in enumerate(counts):
        for e in range(15):
            rows.append({"participant": f"P{i}", "condition": "G", "task": "platter", "which": "final",
                         "skill_hash": f"h{i}", "env_index": e, "success": e < pl,
                         "physics_done": e < ph, "kinematic_done": e < kin})
    return pd.DataFrame(rows)


def test_skill_table_and_spearman_with_interval():
    counts = [(15, 12, 15), (10, 6, 10), (8, 7, 8), (3, 1, 3), (12, 9, 11), (5, 5, 5), (14, 10, 14)]
    res = execution.analyze(_rows(counts))
    t = pd.DataFrame(res["skills"])
    assert list(t["planned"]) == [c[0] for c in counts] and list(t["physics"]) == [c[1] for c in counts]
    s = res["spearman"]
    ref = stats.spearmanr([c[0] for c in counts], [c[1] for c in counts])
    assert math.isclose(s["rho"], ref.statistic) and math.isclose(s["p_value"], ref.pvalue)
    lo, hi = s["ci95"]
    assert -1 < lo < s["rho"] < hi <= 1
    # Fisher z with variance 1.06 / (n - 3)
    z = math.atanh(s["rho"])
    assert math.isclose(math.atanh(hi) - z, 1.959963984540054 * math.sqrt(1.06 / 4), rel_tol=1e-9)


def test_agreement_counts_and_kappa():
    a = execution.agreement(_rows([(15, 10, 12), (15, 15, 15)]))
    assert a["cells"] == 30 and a["agree"] == 28 and a["kinematic_only"] == 2 and a["physics_only"] == 0
    k = np.r_[np.arange(15) < 12, np.ones(15, bool)]
    p = np.r_[np.arange(15) < 10, np.ones(15, bool)]
    po = (k == p).mean()
    pe = k.mean() * p.mean() + (1 - k.mean()) * (1 - p.mean())
    assert math.isclose(a["kappa"], (po - pe) / (1 - pe))


def test_too_few_or_constant_skills_say_why():
    assert "at least 5" in execution.spearman([1, 2], [1, 2])["note"]
    s = execution.spearman([15] * 6, [1, 2, 3, 4, 5, 6])
    assert s["rho"] is None and "planning successes are the same" in s["note"]
    assert execution.analyze(pd.DataFrame()) is None


def test_blocks_read_as_a_report_section():
    res = execution.analyze(_rows([(15, 12, 15), (10, 6, 10), (8, 7, 8), (3, 1, 3), (12, 9, 11)]))
    text = " ".join(b[1] for b in execution.blocks(res) if b[0] == "p")
    assert "Spearman's rho = " in text and "Cohen's kappa" in text and "Sec. VI-D" in text


def test_the_protocol_names_the_task_measure():
    raw = {"analysis": {"primary": {"env_successes": "friedman"}, "task_measure": "physics"}}
    assert AnalysisPlan.from_protocol(raw, 3).task_measure == "physics"
    assert AnalysisPlan.from_protocol({"analysis": {"primary": {"env_successes": "friedman"}}}, 3).task_measure \
        == "kinematic"  # a protocol that does not name it (every one recorded before issue 21)
    bad = problems({"primary": {"env_successes": "friedman"}, "task_measure": "vibes"}, 3, ())
    assert any(path == ("analysis", "task_measure") and "physics" in msg for path, msg in bad)
