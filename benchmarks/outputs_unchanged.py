"""Check that a change leaves the platform's outputs as they were (issue 25: a refactor must not
change simulated sessions' logs, reports or evaluation outcomes).

    /work/main/.venv/bin/python benchmarks/outputs_unchanged.py [--base REV] [--keep DIR]

Builds a `git worktree` of the base revision (default: the merge-base with main, or HEAD~1 when
HEAD is on main) in a temp folder and runs the same small pipeline in it and in this work tree
(uncommitted changes included), each with PYTHONPATH set to its own tree:

    study simulate --participants 2 --seed 3 --protocol protocols/kurenkov2015.toml
    study analyze sim --no-robustness --no-cache        (tables, stats.json, figures, report)
    study evaluate --json sim/S01/<first skill>.json    (15 test environments, physics verdicts)

then compares the outputs file by file and prints `identical` or the first differences (exit
status 0 or 1). Wall-clock fields are normalised before comparing, nothing else:

- MCAP logs are decoded with study/log/reader.py (messages in write order, metadata,
  attachments, the segment report's counts), so MCAP log_time/publish_time, chunk layout and
  compressed bytes are not compared; in message payloads and JSON files the values of `t_wall`,
  `created` (the skill's provenance time), `planning_time_s`, `execution_time_s`, `wall_s`,
  `cpu_s` and `session_id` (a fresh uuid per session) are replaced by a placeholder;
- PDF: `/CreationDate`; SVG: `<dc:date>` and matplotlib's random ids of clip paths and markers
  (renumbered in order of first use, so a structural change still shows);
- everything else (CSV, Markdown, HTML, LaTeX, PNG, the commands' stdout) byte for byte.

Simulated time (`t_mono`, teaching times) is compared, as are plans: their outcomes are decided
by collision-check budgets, not the clock (PlannerConfig.max_time_s is a 60 s safety net), so two
runs of one tree compare identical (checked: `--base HEAD` on a clean tree). About 3 min on the
shared 2-core machine at load 8 (both trees run at once; ~75 s of CPU in all).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: keys whose values are wall-clock readings (or a per-run random id): replaced before comparing
WALL_KEYS = frozenset({"t_wall", "created", "planning_time_s", "execution_time_s", "wall_s", "cpu_s",
                       "session_id"})
#: fields of the reader's SegmentReport that depend on bytes or paths, not on what was logged
REPORT_SKIP = frozenset({"path", "bytes_total", "identity"})
WALL = "<wall-clock>"
CLI = "import sys; from study.cli import main; sys.exit(main())"
PARTICIPANTS, SEED = 2, 3
INPUT = "input"  # the run folder's copy of the tree's protocol (not an output)


def git(*args: str, cwd: Path = ROOT) -> str:
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True, text=True).stdout.strip()


def default_base() -> str:
    head = git("rev-parse", "HEAD")
    try:
        base = git("merge-base", "main", "HEAD")
    except subprocess.CalledProcessError:
        base = head
    return git("rev-parse", "HEAD~1") if base == head else base


# -- running the pipeline in one tree ----------------------------------------------------------------
def run_pipeline(tree: Path, out: Path, python: str) -> list[str]:
    """Run simulate, then analyze and evaluate side by side, in `out` with PYTHONPATH=`tree`.

    Returns the problems (a command that failed, or a tree whose `study` was not imported from it)."""
    out.mkdir(parents=True)
    env = dict(os.environ, PYTHONPATH=str(tree))
    problems: list[str] = []

    def cli(name: str, *args: str) -> subprocess.Popen:
        return subprocess.Popen([python, "-c", CLI, name, *args], cwd=out, env=env,
                                stdout=open(out / f"{name}.stdout", "w"), stderr=open(out / f"{name}.stderr", "w"))

    def done(name: str, p: subprocess.Popen) -> bool:
        if p.wait() != 0:
            err = (out / f"{name}.stderr").read_text().strip().splitlines()
            problems.append(f"{tree}: study {name} exited {p.returncode}: {err[-1] if err else ''}")
            return False
        return True

    where = subprocess.run([python, "-c", "import study; print(study.__file__)"], cwd=out, env=env,
                           capture_output=True, text=True).stdout.strip()
    if not where.startswith(str(tree) + os.sep):
        return [f"{tree}: `import study` found {where or 'nothing'}, not this tree (PYTHONPATH ignored?)"]
    # the same relative path in both runs (the log records the path it was given)
    (out / INPUT).mkdir()
    protocol = str(Path(INPUT) / "kurenkov2015.toml")
    shutil.copy(tree / "protocols" / "kurenkov2015.toml", out / protocol)
    if not done("simulate", cli("simulate", "--participants", str(PARTICIPANTS), "--seed", str(SEED),
                                "--protocol", protocol, "--out", "sim", "--no-progress")):
        return problems
    skills = sorted(p for p in (out / "sim" / "S01").glob("*.json") if not p.stem.endswith("_pre_edit"))
    analyze = cli("analyze", "sim", "--out", "report", "--no-robustness", "--no-cache", "--jobs", "1",
                  "--no-progress")
    evaluate = cli("evaluate", str(skills[0].relative_to(out)), "--json", "--jobs", "1", "--no-progress") if skills else None
    done("analyze", analyze)
    if evaluate is None:
        problems.append(f"{tree}: simulate wrote no skill for S01")
    else:
        done("evaluate", evaluate)
    return problems


# -- normalising and comparing -----------------------------------------------------------------------
def scrub(x: Any) -> Any:
    """`x` with the values of the wall-clock keys replaced, at any depth."""
    if isinstance(x, dict):
        return {k: (WALL if k in WALL_KEYS and v is not None else scrub(v)) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [scrub(v) for v in x]
    return x


def decoded_mcap(path: Path) -> dict:
    from study.log.reader import read_segment_full

    messages, report, metadata, attachments = read_segment_full(path)
    rep = {k: v for k, v in vars(report).items() if k not in REPORT_SKIP}
    return {"messages": [{ch: scrub(m)} for ch, m in messages],  # a difference reads messages[i]./channel.field
            "metadata": [[name, scrub(m)] for name, m in metadata],
            "attachments": [[name, media, data.decode("latin-1")] for name, media, data in attachments],
            "segment report": rep}


def _renumber(pattern: str, text: str) -> str:
    seen: dict[str, str] = {}
    return re.sub(pattern, lambda m: seen.setdefault(m.group(0), f"id{len(seen)}"), text)


def normalised(path: Path) -> Any:
    """What is compared of one output file (a decoded structure or bytes)."""
    suffix = path.suffix.lower()
    if suffix == ".mcap":
        return decoded_mcap(path)
    if suffix == ".json" or path.name == "evaluate.stdout":
        try:
            return scrub(json.loads(path.read_text()))
        except ValueError:
            return path.read_bytes()
    if suffix == ".svg":
        text = re.sub(r"<dc:date>[^<]*</dc:date>", "<dc:date/>", path.read_text())
        return _renumber(r'(?<=id=")[\w-]*[0-9a-f]{10}(?=")|(?<=#)[\w-]*[0-9a-f]{10}\b', text)
    if suffix == ".pdf":
        return re.sub(rb"/CreationDate \(D:[^)]*\)", b"/CreationDate ()", path.read_bytes())
    return path.read_bytes()


def differences(a: Any, b: Any, where: str = "", limit: int = 5) -> list[str]:
    """The first `limit` places where `a` (base) and `b` (work) differ, as 'where: base -> work'."""
    out: list[str] = []

    def short(v: Any) -> str:
        s = repr(v)
        return s if len(s) <= 120 else s[:117] + "..."

    def walk(x: Any, y: Any, at: str) -> None:
        if len(out) >= limit:
            return
        if isinstance(x, dict) and isinstance(y, dict):
            for k in list(x) + [k for k in y if k not in x]:
                if k not in y or k not in x:
                    out.append(f"{at}.{k}: {'absent' if k not in x else short(x[k])} -> "
                               f"{'absent' if k not in y else short(y[k])}")
                else:
                    walk(x[k], y[k], f"{at}.{k}")
        elif isinstance(x, list) and isinstance(y, list):
            for i, (p, q) in enumerate(zip(x, y)):
                walk(p, q, f"{at}[{i}]")
            if len(x) != len(y) and len(out) < limit:
                out.append(f"{at}: {len(x)} items -> {len(y)}")
        elif isinstance(x, (bytes, str)) and type(x) is type(y) and (len(x) > 120 or len(x.splitlines()) > 1):
            if x != y:  # a long text or file: the first line that differs
                lx, ly = x.splitlines(), y.splitlines()
                line = next((n for n, (p, q) in enumerate(zip(lx, ly)) if p != q), min(len(lx), len(ly)))
                out.append(f"{at} line {line + 1}: {short(lx[line] if line < len(lx) else 'end')} -> "
                           f"{short(ly[line] if line < len(ly) else 'end')}")
        elif x != y:
            out.append(f"{at}: {short(x)} -> {short(y)}")

    walk(a, b, where)
    return out


def outputs(folder: Path) -> dict[str, Path]:
    return {str(p.relative_to(folder)): p for p in sorted(folder.rglob("*"))
            if p.is_file() and not p.name.endswith(".stderr") and p.relative_to(folder).parts[0] != INPUT}


def compare(base: Path, work: Path, max_files: int = 8) -> list[str]:
    a, b = outputs(base), outputs(work)
    lines = [f"only in base: {n}" for n in a if n not in b] + [f"only in work tree: {n}" for n in b if n not in a]
    differing = 0
    for name in (n for n in a if n in b):
        d = differences(normalised(a[name]), normalised(b[name]))
        if d:
            differing += 1
            if differing <= max_files:
                lines.append(f"{name}:")
                lines += [f"    {x}" for x in d]
    if differing > max_files:
        lines.append(f"... and {differing - max_files} more file(s) differ")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", help="base git revision (default: merge-base with main, or HEAD~1 on main)")
    ap.add_argument("--python", default=sys.executable, help="interpreter for both trees (default: this one)")
    ap.add_argument("--keep", metavar="DIR", help="keep the runs' outputs here (base/ and work/)")
    args = ap.parse_args(argv)

    base_rev = git("rev-parse", args.base or default_base())
    tmp = Path(tempfile.mkdtemp(prefix="outputs-unchanged-"))
    runs = Path(args.keep) if args.keep else tmp / "runs"
    if runs.exists() and any(runs.iterdir()):
        print(f"--keep {runs}: the folder is not empty; give a new one", file=sys.stderr)
        return 2
    tree = tmp / "base-tree"
    git("worktree", "add", "--detach", str(tree), base_rev)
    t0 = time.monotonic()
    try:
        print(f"base {base_rev[:10]} ({git('log', '-1', '--format=%s', base_rev)[:70]}) vs work tree {ROOT}")
        problems: dict[str, list[str]] = {}
        jobs = [threading.Thread(target=lambda k=k, t=t: problems.__setitem__(k, run_pipeline(t, runs / k, args.python)))
                for k, t in (("base", tree), ("work", ROOT))]
        for j in jobs:
            j.start()
        for j in jobs:
            j.join()
        failed = problems.get("base", []) + problems.get("work", [])
        if failed:
            print("could not compare:\n  " + "\n  ".join(failed))
            return 2
        lines = compare(runs / "base", runs / "work")
        n = len(outputs(runs / "work"))
        print(f"{'identical' if not lines else 'DIFFERENT'}: {n} output files compared "
              f"({time.monotonic() - t0:.0f} s)")
        for line in lines:
            print("  " + line)
        if args.keep:
            print(f"outputs kept in {runs}")
        return 1 if lines else 0
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
