"""Loading a large results CSV: analysis.load.load_csv against pandas.read_csv of the same file.

    python benchmarks/analysis_load.py [--participants 50000] [--repeat 3]

Prints the median wall time of each and their ratio, measured in the same run (the machine is a
shared 2-core box: the ratio moves much less than the times). load_csv does more than read: it
validates every cell, maps conditions and preferences, derives orders and reports problems; the
point is that it stays linear in the rows (the loader it replaced looped participants x rows:
still running after 10 minutes at 34,000 participants).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path


def write_csv(path: Path, n: int) -> None:
    rows = ["participant,condition,position,skill,teaching_time_s,difficulty,preference,"
            "env_successes,env_total"]
    prefs = ("K", "G", "KG")
    for i in range(n):
        for pos, c in enumerate(("K", "G", "KG"), 1):
            rows.append(f"P{i},{c},{pos},{('platter', 'pour', 'box')[pos - 1]},"
                        f"{100 + (i * 7 + pos * 13) % 400},{(i + pos) % 7 + 1},{prefs[(i * i) % 3]},"
                        f"{(i + pos) % 16},15")
    path.write_text("\n".join(rows) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--participants", type=int, default=50_000)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    import pandas as pd

    from analysis.load import load_csv

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "big.csv"
        write_csv(p, a.participants)
        ours, base = [], []
        for _ in range(a.repeat):
            t = time.perf_counter()
            pd.read_csv(p)
            base.append(time.perf_counter() - t)
            t = time.perf_counter()
            data = load_csv(p)
            ours.append(time.perf_counter() - t)
        assert len(data.table) == 3 * a.participants
    mo, mb = statistics.median(ours), statistics.median(base)
    print(f"{a.participants:,} participants ({3 * a.participants:,} rows), median of {a.repeat}:")
    print(f"  pandas.read_csv          {mb:7.2f} s")
    print(f"  analysis.load.load_csv   {mo:7.2f} s   ({mo / mb:.0f}x read_csv)")


if __name__ == "__main__":
    main()
