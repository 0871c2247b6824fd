"""`study power` of a between-subjects study (issue 23 item 2): the power simulation runs the
tests the analysis runs on independent groups (Mann-Whitney U, Welch's t; Kruskal-Wallis, Welch's
ANOVA), with N participants split across the groups as `study schedule` assigns them. The
vectorised p values are checked against scipy and pingouin study by study, Welch t's power
against statsmodels' TTestIndPower, and the group sizes against the schedule itself."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from scipy import stats as sps

from analysis import between, power, power_between
from analysis.design import Design
from study.schedule import schedule

from tests.test_design_tests import BETWEEN_BASE, ONE_EACH, _proto

THREE = BETWEEN_BASE.replace('[tasks]', '''[[conditions]]
id = "G2"
name = "GUI, second editor"
mode = "gui"
description = "The editor again, for a third group."
instructions = "Edit the boxes."

[tasks]''') + ONE_EACH + '''
[[between.levels]]
id = "gui2"
name = "Second GUI group"
conditions = ["G2"]
'''


def _draws(rng, sizes, n_sims=60, ties=False):
    if ties:
        return [rng.integers(1, 6, (n_sims, k)).astype(float) for k in sizes]
    return [rng.normal(i * 0.5, 1 + i * 0.5, (n_sims, k)) for i, k in enumerate(sizes)]


@pytest.mark.parametrize("ties", [False, True])
def test_two_group_p_values_are_the_reports_study_by_study(ties):
    rng = np.random.default_rng(1)
    for sizes in [(3, 4), (5, 5), (9, 10)]:
        x, y = _draws(rng, sizes, ties=ties)
        mw, wt = power_between.p_mannwhitney([x, y]), power_between.p_welch_t([x, y])
        for i in range(len(x)):
            if np.ptp(np.r_[x[i], y[i]]) == 0:
                assert mw[i] == 1.0 and wt[i] == 1.0      # the report runs no test: no rejection
                continue
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                assert mw[i] == pytest.approx(float(pg.mwu(x[i], y[i])["p_val"].iloc[0]), abs=1e-12)
                assert wt[i] == pytest.approx(sps.ttest_ind(x[i], y[i], equal_var=False).pvalue, abs=1e-12)


@pytest.mark.parametrize("ties", [False, True])
def test_three_group_p_values_are_the_reports_study_by_study(ties):
    rng = np.random.default_rng(2)
    gs = _draws(rng, (4, 3, 5), ties=ties)
    kw, wa = power_between.p_kruskal(gs), power_between.p_welch_anova(gs)
    for i in range(len(gs[0])):
        samples = [g[i] for g in gs]
        if np.ptp(np.concatenate(samples)) == 0:
            continue
        assert kw[i] == pytest.approx(sps.kruskal(*samples).pvalue, abs=1e-12)
        long = pd.DataFrame([(j, v) for j, s in enumerate(samples) for v in s], columns=["g", "y"])
        if min(np.var(s) for s in samples) > 0:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ref = pg.welch_anova(data=long, dv="y", between="g")["p_unc"].iloc[0]
            assert wa[i] == pytest.approx(ref, rel=1e-9, abs=1e-12)


def test_groups_too_small_for_the_test_never_reject():
    x, y = np.zeros((5, 1)) + [[1.0]], np.arange(10.0).reshape(5, 2)
    assert (power_between.p_welch_t([x, y]) == 1).all()
    assert (power_between.p_welch_anova([x, y, y]) == 1).all()


def test_welch_t_power_matches_statsmodels_at_large_n():
    from statsmodels.stats.power import TTestIndPower

    # a pilot whose groups have exactly mean 0 and 0.6, SD 1: the parametric model's truth
    base = np.random.default_rng(3).normal(size=30)
    base = (base - base.mean()) / base.std(ddof=1)
    samples = [base, base + 0.6]
    n_sims = 4000
    got = power_between.independent_power(samples, "welch_t", {80: [40, 40], 120: [60, 60]}, 0.05,
                                          "parametric", np.random.default_rng(4), n_sims)
    for n, pw in got.items():
        ref = TTestIndPower().power(0.6, nobs1=n // 2, alpha=0.05, ratio=1.0)
        se = np.sqrt(ref * (1 - ref) / n_sims)
        assert abs(pw - ref) < 4 * se, (n, pw, ref)


def _between_table(proto, per_group: int, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    levels = proto.between.levels
    for i in range(per_group * len(levels)):
        lv = levels[i % len(levels)]
        c = lv.conditions[0]
        shift = proto.condition_ids.index(c) * 20.0
        rows.append({"participant": f"P{i + 1:02d}", "condition": c, "position": 1, "skill": None,
                     "teaching_time_s": 40 + shift + rng.normal(0, 8), proto.between.factor: lv.id,
                     "difficulty": float(rng.integers(1, 8))})
    return pd.DataFrame(rows)


@pytest.mark.parametrize("text, tests", [
    (BETWEEN_BASE + ONE_EACH, {"mannwhitney"}),
    (THREE, {"kruskal"}),
    (BETWEEN_BASE + ONE_EACH + '\n[analysis.primary]\nteaching_time_s = "welch_t"\n', {"welch_t"}),
    (THREE + '\n[analysis.primary]\nteaching_time_s = "welch_anova"\n', {"welch_anova"}),
])
def test_power_of_a_between_study_runs_the_independent_tests_on_scheduled_groups(text, tests):
    proto = _proto(text)
    design = Design.from_protocol(proto)
    table = _between_table(proto, 4)
    res = power.estimate(table, design, [5, 10], n_sims=300,
                         has_column=lambda k: k in ("teaching_time_s", "difficulty"))
    df = res.frame()
    assert set(df.test) == tests and set(df.method) == {"resample", "parametric"}
    assert not [n for n in res.notes if "no power model" in n]
    # the group sizes are what `study schedule` gives the first N participants
    alloc, how = power_between.allocation(design, between.layout(table, design), 10)
    slots = schedule(proto, 10)
    for n in (5, 10):
        levels = [s.level for s in slots[:n]]
        want = {lv.conditions[0]: levels.count(lv.id) for lv in proto.between.levels}
        assert alloc[n - 1] == want
    assert "study schedule" in how
    note = next(n for n in res.notes if n.startswith("independent groups"))
    assert "N=5: " in note and "N=10: " in note
    # a large effect on teaching time: power grows with N
    tt = df[df.measure == "teaching_time_s"]
    assert tt[tt.n == 10].power.min() > tt[tt.n == 3].power.max()


def test_study_power_cli_on_a_between_csv(tmp_path, capsys):
    from study.cli import main

    proto_text = BETWEEN_BASE + ONE_EACH + '\n[analysis.primary]\nteaching_time_s = "welch_t"\n'
    (tmp_path / "p.toml").write_text(proto_text)
    _between_table(_proto(proto_text), 5).assign(skill="pour").to_csv(tmp_path / "pilot.csv", index=False)
    rc = main(["power", str(tmp_path / "pilot.csv"), "--protocol", str(tmp_path / "p.toml"), "--n", "6,10",
               "--sims", "200", "--out", str(tmp_path / "pw"), "--no-robustness", "--no-progress"])
    cap = capsys.readouterr()
    out = cap.out
    assert rc == 0, cap.err
    assert "teaching_time_s by welch_t:" in out and "Kinesthetic 3 / GUI 3" in out
    df = pd.read_csv(tmp_path / "pw" / "power.csv")
    assert set(df.test) == {"welch_t"}


MIXED = THREE.replace('conditions = ["K"]', 'conditions = ["K", "G"]').replace(
    'conditions = ["G"]\n', 'conditions = ["G", "G2"]\n').replace('conditions = ["G2"]', 'conditions = ["K", "G2"]').replace(
    'order = ["pour"]', 'order = ["pour", "box"]').replace('[tasks.descriptions]', '[tasks.descriptions]\nbox = "Close the lid."')


def test_power_of_a_mixed_study_tests_each_levels_conditions_within_it():
    proto = _proto(MIXED)
    design = Design.from_protocol(proto)
    rng = np.random.default_rng(0)
    rows = []
    for s in schedule(proto, 9):
        for pos, (c, t) in enumerate(zip(s.order, s.tasks), 1):
            rows.append({"participant": s.participant, "condition": c, "position": pos, "skill": None,
                         "teaching": s.level, "teaching_time_s": rng.uniform(20, 40) + (30 if c == "K" else 0)})
    res = power.estimate(pd.DataFrame(rows), design, [6, 30], n_sims=300,
                         has_column=lambda k: k == "teaching_time_s")
    df = res.frame()
    assert set(df.measure) == {f"teaching_time_s [{lv.name}]" for lv in proto.between.levels}
    assert set(df.test) == {"wilcoxon"}           # two conditions per level: as the report tests them
    note = next(n for n in res.notes if "tested within its participants" in n)
    assert "N=30: Kinesthetic group 10 / GUI group 10 / Second GUI group 10" in note
    k = df[(df.measure == "teaching_time_s [Kinesthetic group]") & (df.method == "resample")].set_index("n").power
    assert k[2] == 0.0 and k[30] > k[6]           # N = 2: one participant in the level, no test
