"""`study power`: simulated power against exact power where it can be computed.

Exact values: the chi-square test's power by enumerating every multinomial outcome (done here
again with itertools and scipy.stats.chisquare, independently of analysis.power), which for the
paper's preferences 0/3/7 gives 0.660 at N = 10 and 1.000 at N = 20 (statsmodels' asymptotic
GofChisquarePower gives 0.681 and 0.941); the paired t's power from the noncentral t
(statsmodels TTestPower).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from analysis import power
from study.cli import main as study_main

TWO_CONDITION_PROTOCOL = '''
[study]
name = "two_modes"
[[conditions]]
id = "A"
name = "Kinesthetic"
mode = "kinesthetic"
[[conditions]]
id = "B"
name = "GUI"
mode = "gui"
[tasks]
order = ["pour", "box"]
[practice]
task = "practice"
[practice.instructions]
kinesthetic = "Practise."
gui = "Practise."
[timing]
teaching_limit_s = 300
warning_s = 240
[surveys]
after_condition = ["difficulty"]
final = ["preference"]
[analysis]
alpha = 0.05
[analysis.primary]
teaching_time_s = "ttest"
'''


def _brute_power(p, n, alpha=0.05):
    total = 0.0
    for x in itertools.product(range(n + 1), repeat=len(p)):
        if sum(x) != n:
            continue
        pmf = math.factorial(n) / math.prod(math.factorial(v) for v in x) * math.prod(
            q ** v for q, v in zip(p, x))
        if sps.chisquare(x).pvalue < alpha:
            total += pmf
    return total


def test_exact_chisquare_power_by_enumeration():
    p = [0, 0.3, 0.7]
    assert power.exact_chisquare_power(p, 10) == pytest.approx(_brute_power(p, 10))
    assert power.exact_chisquare_power(p, 10) == pytest.approx(0.660, abs=5e-4)
    assert power.exact_chisquare_power(p, 20) == pytest.approx(1.000, abs=5e-4)


def _pref_csv(path):
    rows = ["participant,condition,position,skill,preference,env_successes,env_total"]
    prefs = ["K"] * 3 + ["KG"] * 7                    # the paper's 0 / 3 / 7
    for i in range(10):
        for pos, c in enumerate(("K", "G", "KG"), 1):
            rows.append(f"P{i + 1},{c},{pos},{['platter', 'pour', 'box'][pos - 1]},{prefs[i]},"
                        f"{(i * 3 + pos * 5) % 16},15")
    path.write_text("\n".join(rows) + "\n")
    return path


def test_power_cli_chisquare_matches_the_exact_power(tmp_path, capsys):
    csv = _pref_csv(tmp_path / "pilot.csv")
    out = tmp_path / "pw"
    assert study_main(["power", str(csv), "--n", "6,10,20", "--out", str(out), "--sims", "4000"]) == 0
    text = capsys.readouterr().out
    df = pd.read_csv(out / "power.csv")
    assert list(df.columns) == ["measure", "test", "n", "power", "ci_low", "ci_high", "method", "requested"]
    # every N from 2 to the largest asked, the asked ones flagged: the smallest N can be checked
    for _, g in df.groupby(["measure", "test", "method"]):
        assert g.n.tolist() == list(range(2, 21))
        assert g[g.requested].n.tolist() == [6, 10, 20]
    ex = df[(df.measure == "preference") & (df.method == "exact")].set_index("n")
    for n in (2, 3, 7, 13):
        assert ex.loc[n, "power"] == pytest.approx(_brute_power([0, 0.3, 0.7], n))
    smallest = next(line for line in text.splitlines() if line.strip().startswith("exact"))
    first = int(ex[ex.power >= 0.8].index.min())
    assert f"smallest N reaching 80%: {first}" in smallest
    pref = df[(df.measure == "preference") & (df.test == "chisquare")].set_index(["method", "n"])
    for n in (6, 10, 20):
        exact = _brute_power([0, 0.3, 0.7], n)
        assert pref.loc[("exact", n), "power"] == pytest.approx(exact)
        # the simulation agrees with the exact value within 4 Monte Carlo SEs (a 95 % CI misses
        # 1 in 20 of the N checked: too brittle for a test of every N)
        sim = pref.loc[("resample", n), "power"]
        assert abs(sim - exact) <= 4 * np.sqrt(max(exact * (1 - exact), 1e-4) / 4000) + 1e-9, (n, sim, exact)
        assert pref.loc[("resample", n), "ci_low"] <= sim <= pref.loc[("resample", n), "ci_high"]
    for ext in ("png", "pdf", "svg"):
        assert (out / f"power.{ext}").stat().st_size > 5000
    assert "smallest N reaching 80%" in text and "preference by chisquare" in text
    # teaching time and difficulty are the plan's primary measures but not in this pilot: said so
    assert "teaching_time_s: not in the pilot's data" in text


def test_power_jobs_give_the_same_curves(tmp_path):
    from analysis.load import load

    data = load(_pref_csv(tmp_path / "pilot.csv"))
    kw = dict(n_sims=100, seed=5, has_column=data.has_column)
    one = power.estimate(data.table, data.design, [4], n_jobs=1, **kw).frame()
    two = power.estimate(data.table, data.design, [4], n_jobs=2, **kw).frame()
    pd.testing.assert_frame_equal(one, two)
    assert set(one.method) >= {"resample", "exact"} and one.n.tolist()[:3] == [2, 3, 4]


def test_power_paired_t_matches_the_noncentral_t(tmp_path):
    from statsmodels.stats.power import TTestPower

    rng = np.random.default_rng(4)
    n = 40
    a = rng.normal(120, 20, n)            # well inside 0..300 s: the model clips at the limit
    b = a + rng.normal(12, 25, n)                   # the pilot's effect
    proto = tmp_path / "two.toml"
    proto.write_text(TWO_CONDITION_PROTOCOL)
    rows = ["participant,condition,position,skill,teaching_time_s"]
    for i in range(n):
        rows += [f"P{i},A,1,pour,{a[i]:.3f}", f"P{i},B,2,box,{b[i]:.3f}"]
    csv = tmp_path / "pilot.csv"
    csv.write_text("\n".join(rows) + "\n")
    out = tmp_path / "pw"
    assert study_main(["power", str(csv), "--protocol", str(proto), "--n", "8,15,25",
                       "--out", str(out), "--sims", "4000"]) == 0
    df = pd.read_csv(out / "power.csv")
    par = df[(df.test == "ttest") & (df.method == "parametric")].set_index("n")
    d = b - a
    dz = d.mean() / d.std(ddof=1)                   # the parametric model's effect size
    for nn in (8, 15, 25):
        exact = TTestPower().power(effect_size=dz, nobs=nn, alpha=0.05)
        assert par.loc[nn, "ci_low"] - 0.005 <= exact <= par.loc[nn, "ci_high"] + 0.005, (nn, exact)


def test_power_bad_input_is_an_error_naming_what_is_missing(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert study_main(["power", str(empty), "--n", "10"]) == 2
    assert "no session.mcap" in capsys.readouterr().err
    header = tmp_path / "h.csv"
    header.write_text("participant,condition,position,skill,preference\n")
    assert study_main(["power", str(header), "--n", "10"]) == 2
    assert "no rows" in capsys.readouterr().err
    blank = tmp_path / "b.csv"
    blank.write_text("participant,condition,position,skill,teaching_time_s\n"
                     "P1,K,1,platter,\nP1,G,2,pour,\nP1,KG,3,box,\n")
    assert study_main(["power", str(blank), "--n", "10"]) == 2
    assert "teaching_time_s" in capsys.readouterr().err
    assert study_main(["power", str(header), "--n", "ten"]) == 2


def test_vectorised_p_values_equal_the_report_tests():
    """The power simulation's one-array p values are the report's tests (scipy / analysis)."""
    from analysis import within
    from analysis.preference import exact_multinomial

    counts = np.array([[0, 3, 7], [3, 3, 4], [10, 0, 0], [1, 2, 7]], float)
    assert power.p_exact_counts(counts) == pytest.approx(
        [exact_multinomial(c.astype(int))["p_probability"] for c in counts])
    assert power.p_chisquare_counts(counts) == pytest.approx([sps.chisquare(c).pvalue for c in counts])
    rng = np.random.default_rng(0)
    x = rng.normal(0, 1, (5, 9, 3)) + np.array([0, 0.5, 1])
    wides = [pd.DataFrame(xi, columns=["a", "b", "c"]) for xi in x]
    for w, pf, pgg in zip(wides, power.p_friedman(x), power.p_anova_gg(x)):
        w.index.name = "participant"
        assert pf == pytest.approx(sps.friedmanchisquare(*w.to_numpy().T).pvalue)
        assert pgg == pytest.approx(within.anova_rm(w, "y").p_value)
    x2 = x[..., :2]
    assert power.p_ttest(x2) == pytest.approx([sps.ttest_rel(a[:, 0], a[:, 1]).pvalue for a in x2])
    assert power.p_wilcoxon(x2) == pytest.approx([sps.wilcoxon(a[:, 0], a[:, 1]).pvalue for a in x2])


@pytest.mark.parametrize("n", [2, 5, 8, 11, 13, 14, 25])
def test_wilcoxon_p_per_study_with_ties_and_zeros_equals_scipys_own_test(n):
    # Likert-like answers: ties and zero differences in most studies, a few tie-free ones between
    # them; each study's p must be what scipy.stats.wilcoxon gives that study alone (the report's
    # test), whatever the other studies in the batch hold
    # (scipy's own p of a tied study above n = 10 enumerates 2^n sign flips, ~0.5 s a study: fewer
    # studies there keep the check without a minute of scipy)
    rng = np.random.default_rng(n)
    studies = 60 if n <= 10 else 16
    x = rng.integers(1, 6, size=(studies, n, 2)).astype(float)
    x[::4] += rng.normal(size=(studies // 4, n, 2))
    want = []
    for a in x:
        d = a[:, 0] - a[:, 1]
        want.append(sps.wilcoxon(d).pvalue if (d != 0).any() else 1.0)
    assert power.p_wilcoxon(x) == pytest.approx(np.nan_to_num(want, nan=1.0), rel=1e-12, abs=1e-15)
