"""benchmarks/outputs_unchanged.py compares outputs with only the wall-clock fields normalised:
runs that differ in wall-clock readings compare equal, a changed result does not."""

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("outputs_unchanged", ROOT / "benchmarks" / "outputs_unchanged.py")
ou = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ou)


def _run(folder: Path, result: dict, svg_id: str, date: str, extra: str = "") -> Path:
    (folder / "sim" / "S01").mkdir(parents=True)
    (folder / "sim" / "S01" / "1_K_platter.json").write_text(json.dumps(
        {"name": "S01_1_K_platter", "keyframes": [{"center": [0.4, 0.0, 0.1]}],
         "provenance": {"kind": "learned", "created": date}}))
    (folder / "evaluate.stdout").write_text(json.dumps(result))
    (folder / "figure.svg").write_text(
        f'<svg><metadata><dc:date>{date}</dc:date></metadata><defs><path id="m{svg_id}" d="M 0 0"/></defs>'
        f'<g clip-path="url(#p{svg_id})"><use xlink:href="#m{svg_id}" x="1.5"/></g>{extra}</svg>')
    (folder / "figure.pdf").write_bytes(b"%PDF-1.4\n/CreationDate (D:" + date.encode() + b")\nstream 1 2 3\n")
    (folder / "tidy.csv").write_text("participant,teaching_time_s\nS01,311.801\n")
    return folder


def _result(success: bool, planning_time_s: float) -> dict:
    return {"successes": 1 if success else 0, "total": 1,
            "results": [{"environment": "platter-01", "success": success, "planning_time_s": planning_time_s}]}


def test_runs_differing_only_in_wall_clock_fields_compare_identical(tmp_path):
    a = _run(tmp_path / "a", _result(True, 6.9), "0123456789", "2026-12-22T10:26:56")
    b = _run(tmp_path / "b", _result(True, 4.7), "abcdef0123", "2026-12-22T10:28:02")
    assert ou.compare(a, b) == []


def test_a_changed_result_or_figure_is_reported_where_it_changed(tmp_path):
    a = _run(tmp_path / "a", _result(True, 6.9), "0123456789", "2026-12-22T10:26:56")
    b = _run(tmp_path / "b", _result(False, 6.9), "abcdef0123", "2026-12-22T10:26:56", extra="<text>new</text>")
    (b / "tidy.csv").write_text("participant,teaching_time_s\nS01,311.802\n")
    (b / "stats.json").write_text("{}")
    lines = "\n".join(ou.compare(a, b))
    assert "only in work tree: stats.json" in lines
    assert ".results[0].success: True -> False" in lines and ".successes: 1 -> 0" in lines
    assert "figure.svg" in lines and "tidy.csv" in lines and "line 2: b'S01,311.801' -> b'S01,311.802'" in lines
    assert "figure.pdf" not in lines  # only its creation date differs


def test_wall_clock_keys_are_scrubbed_at_any_depth_and_nothing_else():
    got = ou.scrub({"t_wall": 1.0, "t_mono": 2.0, "plan": {"planning_time_s": 0.3, "success": True},
                    "keyframes": [{"planning_time_s": 0.1, "index": 0}], "session_id": "9492804b"})
    assert got == {"t_wall": ou.WALL, "t_mono": 2.0, "plan": {"planning_time_s": ou.WALL, "success": True},
                   "keyframes": [{"planning_time_s": ou.WALL, "index": 0}], "session_id": ou.WALL}
