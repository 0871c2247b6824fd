"""`study export foxglove SESSION OUT.mcap`: a session log as Foxglove messages for its 3D panel."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from study.commands import options


def register(subparsers) -> None:
    """Add the `study export` subcommand, its options and help to `subparsers` (`run` is its func)."""
    p = subparsers.add_parser("export", help="export a session log for other tools (Foxglove)",
                              description="Export a session's log to another tool's format. "
                                          "`study export foxglove SESSION OUT.mcap` writes the arm, task objects, "
                                          "c-keyframe boxes, recorded keyframes, previews and events as Foxglove's "
                                          "well-known messages on the session's timeline (docs/foxglove.md).")
    sub = p.add_subparsers(dest="export_format", metavar="FORMAT")
    f = sub.add_parser("foxglove", help="an MCAP of foxglove.SceneUpdate / FrameTransforms / Log messages",
                       description="Write SESSION (a participant folder or .mcap log, all resume segments) as an "
                                   "MCAP file of Foxglove's official message schemas (from foxglove-sdk): the arm "
                                   "posed by forward kinematics of the logged joint states, the task objects, the "
                                   "c-keyframe boxes with orientation arrows, recorded keyframes, previews and one "
                                   "foxglove.Log per event, with log_time on the session's timeline. Open OUT in "
                                   "Foxglove and add a 3D panel (frame: world) and a Log panel. The session log is "
                                   "only read, never changed.")
    f.add_argument("session", metavar="SESSION", help="a participant folder (e.g. sessions/P01) or one .mcap log")
    f.add_argument("out", metavar="OUT.mcap", help="the file to write (refused if it exists, unless --overwrite)")
    f.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    options.add_progress(f)
    f.set_defaults(func=run)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def run(args: argparse.Namespace) -> int:
    """Do `study export` with the parsed `args`; returns the exit status (0 on success)."""
    from study.export import ExportError
    from study.export.foxglove import check_output, export_foxglove
    from study.export.timeline import read_timeline

    try:
        check_output(Path(args.out), args.overwrite)  # before anything is read or drawn
        timeline = read_timeline(args.session)
        if timeline.salvaged:
            print(f"warning: {args.session}: the log was salvaged; exporting what could be read.\n{timeline.report}",
                  file=sys.stderr)
        with options.progress(total=len(timeline.records), desc="exporting", unit="record",
                              enabled=not args.no_progress) as bar:
            result = export_foxglove(timeline, args.out, overwrite=args.overwrite, progress=bar.update)
    except ExportError as e:
        print(f"study export: {e}", file=sys.stderr)
        return 2
    print(result.summary())
    return 0
