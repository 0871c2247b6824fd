"""Physics measure vs kinematic measure (issue 21): `python benchmarks/physics.py [--repeat N] [--table]`.

1. Whole process: `study evaluate SKILL --measure physics` against `--measure kinematic` for the
   natural skill of each task (15 test environments, --jobs 2), as a user runs it; wall and CPU
   (children's user + sys) medians of --repeat runs, and their ratio (target: physics <= 2x).
2. With --table: the 30 x 15 physics table (30 scaled natural platter skills, 15 environments,
   2 workers), wall seconds, against the same table with the kinematic measure in this run.

Ratios are within one run on this machine (shared, noisy: quote medians).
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

ROOT = Path(__file__).resolve().parent.parent


def _run(args: list[str]) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "study.cli", *args], capture_output=True, text=True,
                       cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(r.stderr)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def whole_process(repeat: int) -> None:
    from ckf.planning import skill_from_natural
    from ckf.tasks import TASKS

    print(f"{'task':9s} {'kinematic wall/CPU s':>22s} {'physics wall/CPU s':>20s} {'ratio wall':>11s} {'ratio CPU':>10s}")
    with tempfile.TemporaryDirectory() as tmp:
        for task in TASKS:
            path = Path(tmp) / f"{task}.json"
            skill_from_natural(task).save(path)
            res = {"kinematic": [], "physics": []}
            for _ in range(repeat):
                for m in res:  # interleaved, so that load changes hit both alike
                    res[m].append(_run(["evaluate", str(path), "--measure", m, "--jobs", "2", "--no-progress"]))
            kw = statistics.median(w for w, _ in res["kinematic"])
            kc = statistics.median(c for _, c in res["kinematic"])
            pw = statistics.median(w for w, _ in res["physics"])
            pc = statistics.median(c for _, c in res["physics"])
            print(f"{task:9s} {kw:10.1f} / {kc:9.1f} {pw:9.1f} / {pc:8.1f} {pw / kw:10.2f}x {pc / kc:9.2f}x")


def table() -> None:
    from ckf.planning import skill_from_natural
    from ckf.robustness import evaluate_many

    skills = [skill_from_natural("platter", scale=0.2 + 0.1 * i, name=f"s{i}") for i in range(30)]
    out = {}
    for m in ("kinematic", "physics"):
        t0 = time.perf_counter()
        evaluate_many(skills, "platter", n_jobs=2, measure=m)
        out[m] = time.perf_counter() - t0
    print(f"30 x 15 platter table, 2 workers: kinematic {out['kinematic']:.1f} s, physics {out['physics']:.1f} s "
          f"wall ({out['physics'] / out['kinematic']:.2f}x)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--table", action="store_true")
    a = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f}")
    whole_process(a.repeat)
    if a.table:
        table()


if __name__ == "__main__":
    main()
