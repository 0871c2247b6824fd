"""`study analyze PATH`: a report folder from a sessions folder or a results CSV."""

from __future__ import annotations

import argparse
import sys

from study.commands import options


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "analyze", help="analyse sessions (or a CSV): tables, statistics, figures, report",
        description="Read every session under PATH (or a tidy CSV, columns in docs/analysis.md), "
                    "evaluate each skill's robustness (cached), and write table1.csv, table2.csv, "
                    "tidy.csv, stats.json, PNG figures, report.md and report.html.")
    p.add_argument("path", metavar="PATH", help="a folder of sessions, or a .csv of results")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="report folder (default: PATH/report for a folder, "
                        "<csv folder>/<csv name>_report for a CSV)")
    options.add_jobs(p, "processes for the robustness evaluation")
    p.add_argument("--no-robustness", action="store_true",
                   help="do not evaluate skills in the test environments")
    p.add_argument("--seed", type=int, default=0, help="seed for evaluation and bootstrap (default 0)")
    options.add_progress(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from analysis.report import build_report

    path = Path(args.path)
    if not path.exists():
        print(f"study analyze: {path}: no such folder or file", file=sys.stderr)
        return 2
    try:
        rep = build_report(path, args.out, n_jobs=max(1, args.jobs),
                           robustness=not args.no_robustness, progress=options.show_bar(args),
                           seed=args.seed)
    except (ValueError, FileNotFoundError) as e:
        print(f"study analyze: {e}", file=sys.stderr)
        return 2
    print(rep.summary)
    return 0
