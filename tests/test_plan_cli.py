"""`study plan PROTOCOL --out plan.md`: the declared plan alone; a bad correction is refused."""

from __future__ import annotations

from pathlib import Path

from study.cli import main as study_main
from study.protocol import DEFAULT_PROTOCOL

PAPER = Path(DEFAULT_PROTOCOL).read_text()


def _proto(tmp_path, text):
    p = tmp_path / "p.toml"
    p.write_text(text)
    return p


def test_plan_writes_the_declared_plan(tmp_path):
    text = PAPER.replace("alpha = 0.05", 'alpha = 0.05\ncorrection = "holm"', 1) \
                .replace('teaching_time_s = "friedman"', 'teaching_time_s = "cox"')
    out = tmp_path / "reg" / "plan.md"
    assert study_main(["plan", str(_proto(tmp_path, text)), "--out", str(out)]) == 0
    md = out.read_text()
    assert "| teaching_time_s | cox: Cox proportional hazards" in md
    assert "Correction across the primary tests: Holm" in md
    assert "sha256 `" in md and "Teaching limit per condition: 600 s" in md


def test_a_bad_correction_names_the_field_and_the_values(tmp_path, capsys):
    text = PAPER.replace("alpha = 0.05", 'alpha = 0.05\ncorrection = "bonferroni"', 1)
    assert study_main(["plan", str(_proto(tmp_path, text))]) == 2
    err = capsys.readouterr().err
    assert "analysis.correction" in err and '"none" or "holm"' in err
