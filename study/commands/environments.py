"""`study environments [--task T]`: list and describe the stored robustness test environments."""

from __future__ import annotations

import argparse
import json
import sys


def register(subparsers) -> None:
    """Add the `study environments` subcommand, its options and help to `subparsers` (`run` is its func)."""
    p = subparsers.add_parser(
        "environments", help="list and describe the robustness test environments",
        description="The 15 stored test environments per task: obstacles (kind, size, position) "
                    "and what each one is meant to test.")
    p.add_argument("--task", default=None, help="only this task (default: all)")
    p.add_argument("--set", choices=("test", "training"), default="test", dest="which",
                   help="test: the 15 robustness test environments (default); training: the separate "
                        "set used only for live feedback while teaching")
    p.add_argument("--json", action="store_true", help="print as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Do `study environments` with the parsed `args`; returns the exit status (0 on success)."""
    from ckf.environments import EnvironmentDataError, describe, load_environments
    from ckf.tasks import TASKS, UnknownTaskError, get_task

    try:
        tasks = [get_task(args.task).name] if args.task else list(TASKS)
    except UnknownTaskError as e:
        print(f"study environments: --task: {e}", file=sys.stderr)
        return 2
    try:
        if args.json:
            print(json.dumps({t: [e.to_dict() for e in load_environments(t, which=args.which)] for t in tasks}, indent=1))
            return 0
        for t in tasks:
            envs = load_environments(t, which=args.which)
            print(f"== {t}: {len(envs)} {args.which} environments ==")
            print(describe(envs))
    except EnvironmentDataError as e:
        print(f"study environments: {e}", file=sys.stderr)
        return 2
    return 0
