"""`study analyze` of a results CSV at 100, 500 and 2,500 participants (issue 24: <= 30 s wall at
2,500 on 2 cores, and no worse than linear in participants).

    python benchmarks/analyze_scale.py [--sizes 100,500,2500] [--repeat 3] [--profile]

Each size is a CSV of two conditions (K, G: 2 rows per participant, counterbalanced) with times,
difficulty, preference, robustness counts and the three count columns; analyzed in a fresh
process with `--no-robustness --figures png` (what the statistics and the report cost, not the
planner). Prints the median wall and CPU time per size, the CPU ratio to the smallest size, and
the ratio of the CPU per participant to the smallest size's (1.0 = linear; below 1: fixed costs
amortised). On a shared machine read the CPU columns: the wall time there is mostly waiting.
--profile adds a cProfile of the largest size in this process: the functions where time goes.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def write_csv(path: Path, n: int, conditions: tuple[str, ...] = ("K", "G")) -> None:
    rows = ["participant,condition,position,skill,teaching_time_s,difficulty,preference,env_successes,env_total,"
            "n_demonstrations,n_keyframes,n_gui_edits"]
    tasks = ("platter", "pour", "box")
    for i in range(n):
        order = conditions if i % 2 == 0 else conditions[::-1]
        for pos, c in enumerate(order, 1):
            shift = 25 if c == conditions[0] else 0  # a real effect, so the tests have something to find
            rows.append(f"P{i:05d},{c},{pos},{tasks[pos - 1]},{100 + shift + (i * 7 + pos * 13) % 400},"
                        f"{(i * 3 + pos) % 7 + 1},{conditions[(i * i) % len(conditions)]},{(i + pos) % 16},15,"
                        f"{1 + i % 5},{2 + i % 9},{i % 4}")
    path.write_text("\n".join(rows) + "\n")


def analyze_once(csv: Path, out: Path) -> tuple[float, float]:
    """(wall s, CPU s of the process): on a shared machine the CPU time moves much less than the wall."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "study.cli", "analyze", str(csv), "--out", str(out), "--no-robustness",
                        "--no-progress", "--figures", "png"], capture_output=True, text=True, cwd=REPO)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"study analyze failed on {csv}:\n{r.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def profile(csv: Path, out: Path, top: int = 25) -> None:
    import cProfile
    import pstats

    sys.path.insert(0, str(REPO))
    from study.cli import main

    prof = cProfile.Profile()
    prof.runcall(main, ["analyze", str(csv), "--out", str(out), "--no-robustness", "--no-progress", "--figures", "png"])
    pstats.Stats(prof).sort_stats("cumulative").print_stats(top)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="100,500,2500")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", action="store_true")
    a = ap.parse_args()
    sizes = [int(s) for s in a.sizes.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        medians, cpus = {}, {}
        for n in sizes:
            csv = tmp / f"p{n}.csv"
            write_csv(csv, n)
            runs = [analyze_once(csv, tmp / f"r{n}_{k}") for k in range(a.repeat)]
            medians[n] = statistics.median(w for w, _ in runs)
            cpus[n] = statistics.median(c for _, c in runs)
        base = sizes[0]
        print(f"{'participants':>12} {'wall s':>8} {'CPU s':>8} {'x CPU':>6} {'x CPU per participant':>22}")
        for n in sizes:
            print(f"{n:>12} {medians[n]:>8.2f} {cpus[n]:>8.2f} {cpus[n] / cpus[base]:>6.2f} "
                  f"{(cpus[n] / n) / (cpus[base] / base):>22.2f}")
        if a.profile:
            profile(tmp / f"p{sizes[-1]}.csv", tmp / "rprof")


if __name__ == "__main__":
    main()
