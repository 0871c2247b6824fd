"""`study evaluate SKILL.json [--task T]`: plan a skill in the task's test environments."""

from __future__ import annotations

import argparse
import json
import sys

from study.commands import options


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "evaluate", help="robustness of a skill: plan it in the task's 15 test environments",
        description="Plan the skill in each stored test environment of its task (or --task) and "
                    "print one line per environment and the totals, e.g. 'plans 11/15, does the "
                    "task 9/15': planning success (the paper's measure) and task-valid success "
                    "(the planned motion does the task, and so do at least 3/4 of the goal "
                    "samples drawn in its boxes).")
    p.add_argument("skill", metavar="SKILL.json", help="a skill file written by Skill.save / the GUI")
    p.add_argument("--task", default=None, help="task whose environments to use (default: the skill's own)")
    options.add_jobs(p)
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="run on a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--seed", type=int, default=0, help="planning seed (default 0)")
    p.add_argument("--physics", action="store_true",
                   help="also execute each plan in MuJoCo physics (object welded while grasped, hinged lid "
                        "pushed by the hand) and check the task on the simulated end state; lists where the "
                        "kinematic and the physics verdicts differ (slow: 1-3 s per environment)")
    p.add_argument("--json", action="store_true", help="print the result as JSON instead of a table")
    options.add_progress(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ckf.skill import Skill, SkillFormatError
    from ckf.tasks import UnknownTaskError, get_task

    try:
        skill = Skill.load(args.skill)
    except (SkillFormatError, FileNotFoundError) as e:
        print(f"study evaluate: {e}", file=sys.stderr)
        return 2
    task_name = args.task or skill.task
    try:
        task = get_task(task_name)
    except UnknownTaskError as e:
        where = "--task" if args.task else f"{args.skill}: field 'task'"
        print(f"study evaluate: {where}: {e}", file=sys.stderr)
        return 2
    if not skill.keyframes:
        print(f"study evaluate: {args.skill}: field 'keyframes': the skill has no c-keyframes. "
              "Fix: add at least one c-keyframe", file=sys.stderr)
        return 2
    from ckf.environments import EnvironmentDataError
    from ckf.robustness import evaluate

    try:
        result = evaluate(skill, task, n_jobs=args.jobs, scheduler=args.scheduler, seed=args.seed,
                          progress=options.show_bar(args), physics=args.physics)
    except EnvironmentDataError as e:
        print(f"study evaluate: {e}", file=sys.stderr)
        return 2
    if args.json:
        doc = result.to_dict()
        for row in doc["results"]:  # the names an experimenter reads: planned / task_done
            row["planned"] = row["success"]
        print(json.dumps(doc, indent=2))
    else:
        print(f"skill '{skill.name}' ({len(skill)} c-keyframes) in the {task.name} test environments:")
        print(result.table())
        if args.physics:
            diff = result.disagreements()
            if not diff:
                print(f"kinematic and physics verdicts agree in all {result.total} environments")
            for r in diff:
                print(f"verdicts differ in {r.environment}: kinematic "
                      f"{'does the task' if r.task_done else 'fails (' + r.task_reason + ')'}, physics "
                      f"{'does the task' if r.physics_done else 'fails (' + r.physics_reason + ')'}")
    return 0
