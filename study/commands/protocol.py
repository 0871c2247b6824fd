"""`study protocol check FILE`: validate a study protocol, naming the line and field of every error."""

from __future__ import annotations

import argparse
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser("protocol", help="check a study protocol (TOML)",
                              description="Study protocols (TOML, e.g. protocols/kurenkov2015.toml). "
                                          "`study protocol check FILE` validates one.")
    sub = p.add_subparsers(dest="protocol_command", metavar="ACTION")
    c = sub.add_parser("check", help="validate a protocol file and list every problem",
                       description="Validate a study protocol: print every problem as FILE:line N: field: "
                                   "message (with a fix) and exit 1, or print a summary of the study and "
                                   "exit 0.")
    c.add_argument("file", help="the protocol TOML file, e.g. protocols/kurenkov2015.toml")
    c.set_defaults(func=run)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def run(args: argparse.Namespace) -> int:
    from study.protocol import check_protocol, load_protocol
    from study.session.timer import time_phrase

    issues = check_protocol(args.file)
    if issues:
        for issue in issues:
            print(f"{args.file}:{issue}", file=sys.stderr)
        print(f"{args.file}: {len(issues)} problem(s)", file=sys.stderr)
        return 1
    proto = load_protocol(args.file)
    conds = ", ".join(f"{c.id} ({c.mode}{', feedback ' + c.feedback if c.feedback != 'none' else ''})"
                      for c in proto.conditions)
    print(f"{args.file}: OK: study '{proto.name}', conditions {conds}, "
          f"tasks {', '.join(proto.tasks)}, practice '{proto.practice_task}', "
          f"{time_phrase(proto.teaching_limit_s)} per condition (warning after {time_phrase(proto.warning_s)}), "
          f"surveys: after each condition {', '.join(proto.surveys_after_condition) or 'none'}; "
          f"final {', '.join(proto.surveys_final) or 'none'}")
    return 0

