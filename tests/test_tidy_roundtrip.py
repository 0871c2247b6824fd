"""A report's tidy.csv stands alone (issue 23 item 5): with the design.json written beside it,
`study analyze report/tidy.csv` (no --protocol) gives the same tests, p values and signs as the
report it came from, for a within-subjects study (sessions, the paper's protocol, condition
order G-K-KG in the display but K-G-KG in the protocol) and a between-subjects one (a CSV)."""

from __future__ import annotations

import json

import pytest

from analysis.report import build_report
from analysis.synthetic import write_study


def _tests(st: dict) -> dict:
    return {t["name"]: (t["role"], t["statistic"], t["p_value"], t["effect_size"], t.get("estimate"))
            for t in st["tests"]}


def _same(a: dict, b: dict) -> None:
    ta, tb = _tests(a), _tests(b)
    assert set(ta) == set(tb)
    for name, va in ta.items():
        assert tb[name] == pytest.approx(va, nan_ok=True), name
    assert a["plan"] == b["plan"] and a["design"]["conditions"] == b["design"]["conditions"]


def test_sessions_report_tidy_csv_reanalyses_to_the_same_results(tmp_path):
    write_study(tmp_path / "s", n=6, seed=3)
    first = build_report(tmp_path / "s", tmp_path / "r1", robustness=False, figure_formats=(), progress=False)
    assert (first.out / "design.json").is_file()
    again = build_report(first.out / "tidy.csv", tmp_path / "r2", robustness=False, figure_formats=(),
                         progress=False)
    _same(first.stats, again.stats)
    assert "design.json beside the CSV" in again.data.design.source
    md = (tmp_path / "r2" / "report.md").read_text()
    assert "Design from the protocol 'kurenkov2015' in design.json beside the CSV" in md


def test_between_csv_report_tidy_csv_reanalyses_to_the_same_results(tmp_path):
    from tests.test_design_tests import ONE_EACH, BETWEEN_BASE, _proto, A, B

    rows = ["participant,condition,position,skill,teaching_time_s,difficulty,teaching"]
    for i, (c, lv, x) in enumerate([("K", "kin", v) for v in A[:6]] + [("G", "gui", v) for v in B[:6]]):
        rows.append(f"P{i + 1:02d},{c},1,pour,{60 + x},{int(x)},{lv}")
    (tmp_path / "results.csv").write_text("\n".join(rows) + "\n")
    first = build_report(tmp_path / "results.csv", tmp_path / "r1", protocol=_proto(BETWEEN_BASE + ONE_EACH),
                         robustness=False, figure_formats=(), progress=False)
    again = build_report(first.out / "tidy.csv", tmp_path / "r2", robustness=False, figure_formats=(),
                         progress=False)
    _same(first.stats, again.stats)
    assert json.loads((first.out / "design.json").read_text())["tidy"] == "tidy.csv"


def test_a_design_json_of_another_csv_is_not_used(tmp_path):
    write_study(tmp_path / "s", n=4, seed=1)
    first = build_report(tmp_path / "s", tmp_path / "r1", robustness=False, figure_formats=(), progress=False)
    other = first.out / "copy.csv"
    other.write_text((first.out / "tidy.csv").read_text())
    data_source = build_report(other, tmp_path / "r2", robustness=False, figure_formats=(),
                               progress=False).data.design.source
    assert "in design.json beside the CSV" not in data_source and "no design.json for it" in data_source
