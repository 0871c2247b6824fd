"""`study schedule PROTOCOL --participants N [--sessions DIR]`: who gets which conditions, as CSV.

The rows are what `study session` will assign (study.schedule): the sessions already in DIR first
(completed or started), then the next N participants in the order they will be assigned.
"""

from __future__ import annotations

import argparse
import csv
import sys


def register(subparsers) -> None:
    """Add the `study schedule` subcommand, its options and help to `subparsers` (`run` is its func)."""
    p = subparsers.add_parser("schedule", help="the participant schedule of a protocol (CSV)",
                              description="Print the participant schedule of a protocol as CSV: each "
                                          "participant's between-subjects level, condition order and tasks, as "
                                          "`study session` assigns them. With --sessions DIR the sessions "
                                          "already there come first and the rest is what the next sessions "
                                          "in DIR will get (each assumed to complete before the next starts).")
    p.add_argument("protocol", help="the protocol TOML file")
    p.add_argument("--participants", type=int, required=True, metavar="N",
                   help="how many participants to schedule (per level for a measured factor)")
    p.add_argument("--sessions", default=None, metavar="DIR", help="the sessions folder the study runs in")
    p.add_argument("--prefix", default="P", help="participant id prefix (default P: P01, P02, ...)")
    p.add_argument("--out", default=None, help="write the CSV to this file instead of the terminal")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Do `study schedule` with the parsed `args`; returns the exit status (0 on success)."""
    from study.counterbalance import scan_sessions
    from study.protocol import ProtocolError, load_protocol
    from study.schedule import balance, schedule

    if args.participants < 1:
        print("error: --participants must be at least 1", file=sys.stderr)
        return 2
    try:
        proto = load_protocol(args.protocol)
    except ProtocolError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    sessions = scan_sessions(args.sessions) if args.sessions else []
    rows = [s.row(proto) for s in schedule(proto, args.participants, sessions, args.prefix)]
    out = open(args.out, "w", newline="", encoding="utf-8") if args.out else sys.stdout
    try:
        w = csv.DictWriter(out, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    finally:
        if args.out:
            out.close()
    warn = balance(proto, args.participants + sum(1 for s in sessions if s.completed))
    if warn:
        print(f"note: {warn}", file=sys.stderr)
    return 0
