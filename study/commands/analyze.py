"""`study analyze PATH`: a report folder from a sessions folder or a results CSV."""

from __future__ import annotations

import argparse
import sys

from study.commands import options


def register(subparsers) -> None:
    """Add the `study analyze` subcommand, its options and help to `subparsers` (`run` is its func)."""
    p = subparsers.add_parser(
        "analyze", help="analyse sessions (or a CSV): tables, statistics, figures, report",
        description="Read every session under PATH (or a tidy CSV, columns in docs/analysis.md), "
                    "evaluate each skill's robustness (cached), and run the tests the study's "
                    "protocol and its [analysis] plan call for. Writes Tables I and II (CSV and "
                    "LaTeX), tidy.csv, stats.json, figures (PNG, PDF, SVG), report.md and "
                    "report.html.")
    p.add_argument("path", metavar="PATH", help="a folder of sessions, or a .csv of results")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="report folder (default: PATH/report for a folder, "
                        "<csv folder>/<csv name>_report for a CSV)")
    p.add_argument("--protocol", metavar="TOML", default=None,
                   help="the study's protocol (default: the one the sessions recorded; for a CSV, "
                        "the design is read from the CSV's contents)")
    p.add_argument("--measures", metavar="LIST", default=None,
                   help="analyse only these measures, comma-separated (e.g. env_successes,preference)")
    options.add_jobs(p, "processes for the robustness evaluation and the model fits (the report does "
                        "not depend on it)")
    p.add_argument("--no-robustness", action="store_true",
                   help="do not evaluate skills in the test environments")
    p.add_argument("--cache-dir", metavar="DIR", default=None,
                   help="robustness cache folder (default: ~/.cache/ckf-study/robustness, shared by "
                        "every report)")
    p.add_argument("--no-cache", action="store_true",
                   help="evaluate every skill again and store nothing")
    p.add_argument("--figures", metavar="LIST", default="png,pdf,svg",
                   help="figure formats besides PNG, comma-separated (default png,pdf,svg)")
    p.add_argument("--seed", type=int, default=0, help="seed for evaluation and bootstrap (default 0)")
    p.add_argument("--exclude", action="append", default=[], metavar='ID="REASON"',
                   help="leave a participant out of the tables and tests, with the reason (repeatable; "
                        "an exclusions.toml beside the data, ID = \"reason\" per line, works too); "
                        "the data are kept and the report lists each exclusion")
    options.add_progress(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Do `study analyze` with the parsed `args`; returns the exit status (0 on success)."""
    from analysis.load import AnalysisInputError
    from analysis.report import build_report
    from study.protocol import ProtocolError

    path = options.input_path("analyze", args.path)
    if path is None:
        return 2
    formats = tuple(f.strip().lower() for f in args.figures.split(",") if f.strip())
    bad = [f for f in formats if f not in ("png", "pdf", "svg")]
    if bad:
        print(f"study analyze: --figures: unknown format(s) {', '.join(bad)}; use png, pdf, svg",
              file=sys.stderr)
        return 2
    measures = [m.strip() for m in args.measures.split(",") if m.strip()] if args.measures else None
    try:
        rep = build_report(path, args.out, n_jobs=max(1, args.jobs),
                           robustness=not args.no_robustness, progress=options.show_bar(args),
                           seed=args.seed, protocol=args.protocol, cache_dir=args.cache_dir,
                           use_cache=not args.no_cache, measures=measures,
                           figure_formats=formats, exclude=args.exclude)
    except (AnalysisInputError, ProtocolError, FileNotFoundError) as e:
        print(f"study analyze: {e}", file=sys.stderr)
        return 2
    print(rep.summary)
    return 0
