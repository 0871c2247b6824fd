"""`study simulate --jobs 2` against `--jobs 1`: wall time of the same study, runs interleaved.

    python benchmarks/simulate_jobs.py [--participants 8] [--repeat 3] [--protocol TOML] [--no-preview]

Each run is a fresh `study simulate` process into a fresh folder (imports and numba's load
included, as a user pays them). The runs alternate (1, 2, 1, 2, ...) so both see the same load;
prints the median wall and CPU per --jobs, the ratio of the medians (jobs 2 / jobs 1) and the
load average before and after, and checks that both wrote the same assignments.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def simulate_once(out: Path, jobs: int, a: argparse.Namespace) -> tuple[float, float]:
    """(wall s, CPU s of the command and its workers)."""
    cmd = [sys.executable, "-m", "study.cli", "simulate", "--participants", str(a.participants), "--out", str(out),
           "--seed", str(a.seed), "--jobs", str(jobs), "--no-progress"]
    if a.protocol:
        cmd += ["--protocol", a.protocol]
    if a.no_preview:
        cmd.append("--no-preview")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"study simulate --jobs {jobs} failed:\n{r.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def assignments(out: Path) -> dict:
    sys.path.insert(0, str(REPO))
    from study.log import SessionHistory

    return {p.name: SessionHistory.read_ends(p).order for p in sorted(out.iterdir()) if p.is_dir()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--participants", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--protocol", default=None)
    ap.add_argument("--no-preview", action="store_true")
    a = ap.parse_args()
    load0 = os.getloadavg()
    runs: dict[int, list[tuple[float, float]]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        orders = {}
        for k in range(a.repeat):
            for jobs in (1, 2):
                out = tmp / f"j{jobs}_{k}"
                runs[jobs].append(simulate_once(out, jobs, a))
                orders.setdefault(jobs, assignments(out))
        same = orders[1] == orders[2]
    load1 = os.getloadavg()
    med = {j: statistics.median(w for w, _ in r) for j, r in runs.items()}
    cpu = {j: statistics.median(c for _, c in r) for j, r in runs.items()}
    print(f"{a.participants} participants, {a.repeat} runs each, interleaved; "
          f"load average before {load0[0]:.1f}, after {load1[0]:.1f} (1 min), {os.cpu_count()} cores")
    for j in (1, 2):
        print(f"--jobs {j}: median wall {med[j]:.2f} s (runs {', '.join(f'{w:.2f}' for w, _ in runs[j])}), "
              f"median CPU {cpu[j]:.2f} s")
    print(f"ratio of medians, jobs 2 / jobs 1: wall {med[2] / med[1]:.2f}, CPU {cpu[2] / cpu[1]:.2f}")
    print(f"same assignments with --jobs 1 and 2: {'yes' if same else 'NO'}")


if __name__ == "__main__":
    main()
