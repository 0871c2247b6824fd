"""`study replay SESSION [--save FILE.rrd] [--from T] [--to T]`: a session log in the Rerun viewer."""

from __future__ import annotations

import argparse
import sys

from study.commands import options


def register(subparsers) -> None:
    """Add the `study replay` subcommand, its options and help to `subparsers` (`run` is its func)."""
    p = subparsers.add_parser(
        "replay", help="replay a session log in the Rerun viewer (or save it as .rrd)",
        description="Convert a session's MCAP log (all resume segments; a truncated log up to where it "
                    "ends) into a Rerun recording: scene, robot, recorded keyframes, c-keyframe boxes, "
                    "previews, phase, timer and every event, on the session's time line. Spawns the "
                    "viewer, or with --save writes the .rrd file without one. See docs/replay.md.")
    p.add_argument("session", metavar="SESSION",
                   help="a participant folder (e.g. sessions/P01) or one .mcap log file")
    p.add_argument("--save", metavar="FILE.rrd", default=None, help="write the recording here; no viewer")
    p.add_argument("--from", dest="t_from", metavar="T", default=None,
                   help="start at T (seconds on the session clock t_mono, or m:ss); the state so far is shown")
    p.add_argument("--to", dest="t_to", metavar="T", default=None, help="end at T (seconds or m:ss)")
    options.add_progress(p)  # the conversion draws no bar yet; accepted so every long command takes it
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Do `study replay` with the parsed `args`; returns the exit status (0 on success)."""
    from study.replay import ReplayError, convert, parse_time

    try:
        t_from = parse_time(args.t_from) if args.t_from is not None else None
        t_to = parse_time(args.t_to) if args.t_to is not None else None
        result = convert(args.session, save=args.save, spawn=args.save is None, t_from=t_from, t_to=t_to)
    except ReplayError as e:
        print(f"study replay: {e}", file=sys.stderr)
        return 2
    print(result.summary())
    if result.salvaged and result.ends_salvaged:
        print(f"study replay: {args.session}: the log was salvaged (truncated or damaged); the recording "
              "ends where the readable log ends (see the warning above and events/replay)", file=sys.stderr)
    return 0
