"""A 3 x 2 crossed study (protocols/crossed-3x2.toml) of 12 simulated participants: `study
simulate` (target <= 60 s wall) and `study analyze` of it (target <= 30 s wall, on 2 cores;
issue 23), beside the paper's protocol at the same N as the baseline measured in the same run.

    python benchmarks/crossed_study.py [--repeat 3] [--participants 12] [--jobs 2]

Each repeat runs both commands in a fresh process into a fresh folder: simulate with its
defaults (previews on), then analyze with its defaults (every figure format, the robustness of
every skill in the physics) into a robustness cache shared by the repeats of one protocol. The
simulation is deterministic (seed 0), so the first repeat's analyze is the study's first report
("empty cache": 72 skills x 15 environments planned and executed for the crossed study, 36 for
the paper's) and every later one a re-analysis ("cache filled": what every later report costs).
Prints each run, the median wall and CPU time (user + system of the child) per step, and the
ratio of the crossed study's medians to the paper protocol's measured in the same run (three
runs per participant there, six here). On a shared machine read the CPU columns: the wall time
there is mostly waiting for a core.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PROTOCOLS = {"crossed-3x2": REPO / "protocols" / "crossed-3x2.toml",
             "kurenkov2015 (baseline)": REPO / "protocols" / "kurenkov2015.toml"}


def timed(args: list[str]) -> tuple[float, float]:
    """(wall s, CPU s) of `python -m study.cli ARGS` in a fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "study.cli", *args], capture_output=True, text=True, cwd=REPO)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"study {' '.join(args)} failed:\n{r.stderr[-3000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def run(protocol: Path, n: int, jobs: int, tmp: Path, cache: Path) -> dict[str, tuple[float, float]]:
    sessions = tmp / "sessions"
    first = not cache.exists()
    out = {"simulate": timed(["simulate", "--protocol", str(protocol), "--participants", str(n), "--out",
                              str(sessions), "--no-progress"])}
    step = "analyze (empty cache)" if first else "analyze (cache filled)"
    out[step] = timed(["analyze", str(sessions), "--no-progress", "--jobs", str(jobs), "--cache-dir", str(cache),
                       "--out", str(tmp / "report")])
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--participants", type=int, default=12)
    ap.add_argument("--jobs", type=int, default=2, help="analyze --jobs (robustness processes)")
    ap.add_argument("--only-crossed", action="store_true", help="skip the paper-protocol baseline")
    a = ap.parse_args()
    results: dict[str, dict[str, list[tuple[float, float]]]] = {}
    caches = tempfile.TemporaryDirectory()
    for r in range(a.repeat):
        for name, proto in PROTOCOLS.items():
            if a.only_crossed and name != "crossed-3x2":
                continue
            cache = Path(caches.name) / proto.stem
            with tempfile.TemporaryDirectory() as tmp:
                for step, wc in run(proto, a.participants, a.jobs, Path(tmp), cache).items():
                    results.setdefault(name, {}).setdefault(step, []).append(wc)
                    print(f"repeat {r + 1} {name} {step}: wall {wc[0]:.1f} s, CPU {wc[1]:.1f} s", flush=True)
    print(f"\nmedians over {a.repeat} repeat(s), {a.participants} participants, analyze --jobs {a.jobs}:")
    med = {name: {step: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
                  for step, v in steps.items()} for name, steps in results.items()}
    for name, steps in med.items():
        for step, (w, c) in steps.items():
            base = med.get("kurenkov2015 (baseline)", {}).get(step)
            ratio = f"  (x{w / base[0]:.2f} wall, x{c / base[1]:.2f} CPU of the baseline)" \
                if base and name != "kurenkov2015 (baseline)" else ""
            print(f"  {name:26s} {step:22s} wall {w:6.1f} s  CPU {c:6.1f} s{ratio}")
    caches.cleanup()
    targets = {"simulate": 60.0, "analyze (empty cache)": 30.0, "analyze (cache filled)": 30.0}
    for step, (w, _) in med.get("crossed-3x2", {}).items():
        print(f"  target {step}: <= {targets[step]:.0f} s wall: {'met' if w <= targets[step] else 'NOT met'} "
              f"({w:.1f} s)")


if __name__ == "__main__":
    main()
