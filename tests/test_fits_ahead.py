"""`study analyze --jobs N` (analysis.fits_ahead) and the one-pass participants.csv: faster, the same bytes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis import codebook
from analysis.load import load

ROOT = Path(__file__).resolve().parents[1]


def _csv(path: Path, n: int = 14, seed: int = 1) -> Path:
    """A two-condition study with missing values, a locked run and an unequal effect."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        for pos, c in enumerate(("K", "G") if i % 2 == 0 else ("G", "K"), 1):
            rows.append({"participant": f"P{i + 1}", "condition": c, "position": pos,
                         "skill": ("platter", "pour")[pos - 1],
                         "teaching_time_s": float(rng.integers(90, 600)) if (i, pos) != (3, 2) else "",
                         "locked": i == 5 and pos == 1,
                         "difficulty": int(rng.integers(1, 8)) + (c == "G"),
                         "preference": ("K", "G")[i % 3 == 0] if pos == 1 else "",
                         "env_successes": int(rng.integers(0, 16)) if i != 7 else "", "env_total": 15})
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def _report(csv: Path, out: Path, jobs: int) -> dict[str, bytes]:
    r = subprocess.run([sys.executable, "-m", "study.cli", "analyze", str(csv), "--out", str(out), "--no-robustness",
                        "--no-progress", "--figures", "png", "--jobs", str(jobs)],
                       capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()}


@pytest.mark.slow
def test_jobs_2_writes_the_report_of_jobs_1_byte_for_byte(tmp_path):
    csv = _csv(tmp_path / "r.csv")
    one, two = _report(csv, tmp_path / "one", 1), _report(csv, tmp_path / "two", 2)
    assert set(one) == set(two) and {"stats.json", "report.md", "participants.csv"} <= set(one)
    for name in one:   # stats, tables, codebook, figures: the same bytes
        assert one[name] == two[name], name
    assert b"Cox model" in one["stats.json"] and b"MixedLM" in one["report.md"]


def test_fits_run_in_workers_when_asked_and_here_otherwise():
    code = ("import os; from analysis.fits_ahead import FitsAhead\n"
            "with FitsAhead(2) as f:\n"
            "    f.start('a', os.getpid)\n"
            "    print(f.get('a', os.getpid) != os.getpid(), f.get('b', os.getpid) == os.getpid())\n"
            "with FitsAhead(1) as f:\n"
            "    f.start('a', os.getpid)\n"
            "    print(f.get('a', os.getpid) == os.getpid())\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.stdout.split() == ["True", "True", "True"], r.stderr


def _participants_reference(table: pd.DataFrame) -> pd.DataFrame:
    """The per-participant loop participants.csv was first built with (one boolean mask each)."""
    rows = []
    for pid in sorted(table["participant"].astype(str).unique(), key=lambda s: int(s[1:])):
        g = table[table["participant"].astype(str) == pid]
        tt = pd.to_numeric(g["teaching_time_s"], errors="coerce")
        es, et = g["env_successes"], g["env_total"]
        pref = g["preference"].dropna()
        rows.append({"participant": pid,
                     "order": g["order"].dropna().iloc[0] if g["order"].notna().any() else None,
                     "n_conditions": int(g["condition"].nunique()),
                     "total_teaching_time_s": float(tt.sum()) if tt.notna().all() and len(tt) else None,
                     "n_locked": int((g["locked"] == True).sum()),  # noqa: E712
                     "total_env_successes": int(es.sum()) if es.notna().any() else None,
                     "total_env_total": int(et[es.notna()].sum()) if es.notna().any() else None,
                     "preference": pref.iloc[0] if len(pref) else None, "problems": "", "excluded_from": ""})
    df = pd.DataFrame(rows)
    for c in ("n_locked", "total_env_successes", "total_env_total"):
        df[c] = df[c].astype("Int64")
    return df


def test_participants_csv_matches_the_per_participant_loop(tmp_path):
    data = load(_csv(tmp_path / "r.csv", n=23, seed=4))
    got = codebook.participants(data.table, data.design, {"tests": []}, [])
    want = _participants_reference(data.table)
    assert got.to_csv(index=False) == want.to_csv(index=False)
    assert got["total_teaching_time_s"].isna().sum() == 1 and got["total_env_successes"].isna().sum() == 1
