"""Physics measure vs kinematic measure (issue 21): `python benchmarks/physics.py [--repeat N] [--table] [--baseline TREE]`.

1. Whole process: `study evaluate SKILL --measure physics` against `--measure kinematic` for the
   natural skill of each task (15 test environments, --jobs 2), as a user runs it; wall and CPU
   (children's user + sys) medians of --repeat runs, and their ratio (target: physics <= 2x).
2. With --table: the 30 x 15 physics table (30 scaled natural platter skills, 15 environments,
   2 workers), wall and CPU seconds (medians of --repeat), against the same table with the
   kinematic measure in this run (target: physics <= 5 s wall).
3. With --baseline TREE (another checkout, e.g. `git worktree add /tmp/base main`): every figure
   also for TREE, the runs alternating between the trees, and this tree's medians as ratios of
   TREE's; the table's outcomes are compared cell by cell (they must agree).

Ratios are within one run on this machine (shared, noisy: quote medians).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_TABLE = """
import json, sys
from ckf.planning import skill_from_natural
from ckf.robustness import evaluate_many
skills = [skill_from_natural("platter", scale=0.2 + 0.1 * i, name=f"s{i}") for i in range(30)]
res = evaluate_many(skills, "platter", n_jobs=2, measure=sys.argv[1])
print(json.dumps([[e.success, e.task_done, e.task_reason] for r in res for e in r.results]))
"""


def _run(root: Path, args: list[str]) -> tuple[float, float, str]:
    """(wall s, CPU s of the children, stdout) of `python ARGS` in tree `root`."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=root,
                       env={**os.environ, "PYTHONPATH": str(root)})
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(args[:2])} in {root} exited with {r.returncode}:\n{r.stdout[-2000:]}\n{r.stderr[-4000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), r.stdout


def _med(runs: list, i: int) -> float:
    return statistics.median(r[i] for r in runs)


def whole_process(repeat: int, trees: dict[str, Path]) -> None:
    from ckf.planning import skill_from_natural
    from ckf.tasks import TASKS

    print(f"{'task':9s} {'tree':9s} {'kinematic wall/CPU s':>22s} {'physics wall/CPU s':>20s} "
          f"{'ratio wall':>11s} {'ratio CPU':>10s}")
    with tempfile.TemporaryDirectory() as tmp:
        for task in TASKS:
            path = Path(tmp) / f"{task}.json"
            skill_from_natural(task).save(path)
            res = {(t, m): [] for t in trees for m in ("kinematic", "physics")}
            for _ in range(repeat):
                for (t, m), runs in res.items():  # interleaved, so that load changes hit all alike
                    runs.append(_run(trees[t], ["-m", "study.cli", "evaluate", str(path), "--measure", m,
                                                "--jobs", "2", "--no-progress"]))
            for t in trees:
                k, p = res[(t, "kinematic")], res[(t, "physics")]
                print(f"{task:9s} {t:9s} {_med(k, 0):10.1f} / {_med(k, 1):9.1f} {_med(p, 0):9.1f} / {_med(p, 1):8.1f} "
                      f"{_med(p, 0) / _med(k, 0):10.2f}x {_med(p, 1) / _med(k, 1):9.2f}x")
            if len(trees) > 1:
                base = [t for t in trees if t != "this"][0]
                for m in ("kinematic", "physics"):
                    a, b = res[("this", m)], res[(base, m)]
                    print(f"{'':9s} {m} this / {base}: wall {_med(a, 0) / _med(b, 0):.2f}x, CPU {_med(a, 1) / _med(b, 1):.2f}x")


def table(repeat: int, trees: dict[str, Path]) -> None:
    res = {(t, m): [] for t in trees for m in ("kinematic", "physics")}
    for _ in range(repeat):
        for (t, m), runs in res.items():
            runs.append(_run(trees[t], ["-c", _TABLE, m]))
    for t in trees:
        k, p = res[(t, "kinematic")], res[(t, "physics")]
        print(f"30 x 15 platter table, 2 workers, {t}: kinematic {_med(k, 0):.1f} s wall / {_med(k, 1):.1f} s CPU, "
              f"physics {_med(p, 0):.1f} s / {_med(p, 1):.1f} s ({_med(p, 0) / _med(k, 0):.2f}x wall); "
              f"task done kinematic {sum(c[1] for c in json.loads(k[0][2]))}, "
              f"physics {sum(c[1] for c in json.loads(p[0][2]))} of 450")
    if len(trees) > 1:
        base = [t for t in trees if t != "this"][0]
        for m in ("kinematic", "physics"):
            a, b = res[("this", m)], res[(base, m)]
            same = sum(x == y for x, y in zip(json.loads(a[0][2]), json.loads(b[0][2])))
            print(f"  {m} table this / {base}: wall {_med(a, 0) / _med(b, 0):.2f}x, CPU {_med(a, 1) / _med(b, 1):.2f}x; "
                  f"cells equal (plans, verdict, reason) {same} of 450")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--no-whole", action="store_true", help="skip the whole-process figures")
    ap.add_argument("--baseline", metavar="TREE", help="another checkout to measure alternately with this one")
    a = ap.parse_args()
    trees = {"this": ROOT}
    if a.baseline:
        trees["baseline"] = Path(a.baseline).resolve()
    print(f"load average {os.getloadavg()[0]:.1f}")
    if not a.no_whole:
        whole_process(a.repeat, trees)
    if a.table:
        table(a.repeat, trees)
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
