"""`study demo`: the whole pipeline on built-in defaults, as a first look at the platform.

1. learn a skill from the built-in example demonstrations (the paper's method) and print it;
2. plan it with OMPL in its task scene and in the task's 15 test environments;
3. simulate a 10-participant study (`study simulate`) into `sessions/demo/`;
4. analyse it (`study analyze`) and say where the report is.

It runs the same code paths as the separate commands. Sessions already in the output folder
are kept: complete ones are reused, interrupted ones resumed, nothing is overwritten.
"""

from __future__ import annotations

import argparse
import time

from study.commands import options


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `study demo` subcommand, its options and help to `sub` (`run` is its func)."""
    p = sub.add_parser("demo", help="learn a skill, simulate a 10-participant study, analyse it",
                       description=__doc__.split("\n\n")[0] + " Learns and plans a skill, simulates "
                       "a study, analyses it.", formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="platter", help="task whose example demonstrations to learn from")
    p.add_argument("--method", default="paper", choices=("paper", "temporal", "gmm"),
                   help="learning method (see ckf.learn): the paper's k-means + PCA, or a variant")
    p.add_argument("--participants", type=int, default=10, help="simulated participants (default 10)")
    p.add_argument("--out", default="sessions/demo",
                   help="folder for the simulated sessions; existing sessions there are kept and reused")
    p.add_argument("--seed", type=int, default=0, help="seed for learning, planning and simulation")
    options.add_jobs(p, "processes for the robustness evaluation")
    options.add_progress(p)
    p.add_argument("--learn-only", action="store_true", help="stop after learning and planning the skill")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Do `study demo` with the parsed `args`; returns the exit status (0 on success)."""
    from ckf.examples import load_demonstrations
    from ckf.learn import learn_skill
    from ckf.planning import plan_skill
    from ckf.robustness import evaluate

    t0 = time.perf_counter()
    demos = load_demonstrations(args.task)
    skill = learn_skill(demos, args.method, name=f"demo-{args.task}", task=args.task)
    print(f"1. Learned from {len(demos)} built-in demonstrations "
          f"({sum(len(d) for d in demos)} keyframes) of task '{args.task}':")
    print(skill.summary())

    plan = plan_skill(skill, args.task, seed=args.seed)
    print(f"\n2. Planned with OMPL in the '{args.task}' scene: "
          f"{'success' if plan.success else 'failed'} in {plan.planning_time_s * 1000:.0f} ms")
    for k in plan.keyframes:
        print(f"   c-keyframe {k.index + 1}: {'reached' if k.success else 'FAILED: ' + k.reason}")
    rob = evaluate(skill, args.task, n_jobs=args.jobs, seed=args.seed, progress=options.show_bar(args))
    print(f"   robustness: {rob.successes}/{rob.total} test environments")
    if args.learn_only:
        return 0

    from study.cli import main as study_main

    print(f"\n3. Simulating a {args.participants}-participant study into {args.out}/")
    rc = study_main(["simulate", "--participants", str(args.participants), "--out", args.out,
                     "--seed", str(args.seed), "--resume"]
                    + (["--no-progress"] if args.no_progress else []))
    if rc:
        return rc
    print(f"\n4. Analysing {args.out}/")
    rc = study_main(["analyze", args.out, "--jobs", str(args.jobs), "--seed", str(args.seed)]
                    + (["--no-progress"] if args.no_progress else []))
    print(f"\ndemo finished in {time.perf_counter() - t0:.0f} s. Replay a session with "
          f"`study replay {args.out}/S01`.")
    return rc
