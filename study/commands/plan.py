"""`study plan PROTOCOL [--out plan.md]`: the declared analysis plan alone, for pre-registration."""

from __future__ import annotations

import argparse
import sys


def register(subparsers) -> None:
    """Add the `study plan` subcommand, its options and help to `subparsers` (`run` is its func)."""
    p = subparsers.add_parser(
        "plan", help="write the protocol's declared analysis plan (Markdown) for pre-registration",
        description="Write the analysis plan a protocol declares ([analysis]: primary tests, alpha, "
                    "rationale, correction) with its design and data handling, from the protocol "
                    "alone, as Markdown: to stdout, or to --out FILE.")
    p.add_argument("protocol", metavar="PROTOCOL", help="the protocol TOML, e.g. protocols/kurenkov2015.toml")
    p.add_argument("--out", metavar="FILE", default=None, help="write here (default: print it)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Do `study plan` with the parsed `args`; returns the exit status (0 on success)."""
    from pathlib import Path

    from analysis.design import Design
    from analysis.preregistration import plan_markdown
    from study.protocol import ProtocolError, load_protocol

    try:
        proto = load_protocol(args.protocol)
    except (ProtocolError, FileNotFoundError) as e:
        print(f"study plan: {e}", file=sys.stderr)
        return 2
    text = plan_markdown(Design.from_protocol(proto), args.protocol)
    if args.out is None:
        print(text)
        return 0
    out = Path(args.out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    except OSError as e:
        print(f"study plan: cannot write {out}: {e.strerror or e}. Fix: choose another --out",
              file=sys.stderr)
        return 1
    print(f"wrote {out}")
    return 0
