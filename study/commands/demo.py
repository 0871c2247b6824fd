"""`study demo`: the whole pipeline on built-in defaults, as a first look at the platform."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="learn a skill, simulate a 10-participant study, analyse it",
                       description="Learn a skill from the built-in demonstrations and print it.")
    p.add_argument("--task", default="platter", help="task whose example demonstrations to learn from")
    p.add_argument("--method", default="paper", choices=("paper", "temporal", "gmm"))
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ckf.examples import load_demonstrations
    from ckf.learn import learn_skill

    demos = load_demonstrations(args.task)
    skill = learn_skill(demos, args.method, name=f"demo-{args.task}", task=args.task)
    print(f"Learned from {len(demos)} built-in demonstrations "
          f"({sum(len(d) for d in demos)} keyframes) of task '{args.task}':")
    print(skill.summary())
    return 0
