"""`study evaluate SKILL.json [--task T]`: plan a skill in the task's test environments."""

from __future__ import annotations

import argparse
import json
import sys

from study.commands import options

#: the largest planning seed (the one a protocol may give, study.protocol.MAX_SEED)
MAX_SEED = 2**63 - 1


def register(subparsers) -> None:
    """Add the `study evaluate` subcommand, its options and help to `subparsers` (`run` is its func)."""
    p = subparsers.add_parser(
        "evaluate", help="robustness of a skill: plan it in the task's 15 test environments",
        description="Plan the skill in each stored test environment of its task (or --task) and "
                    "print one line per environment and the totals, e.g. 'plans 11/15, does the "
                    "task 9/15': planning success (the paper's measure) and task success: with "
                    "--measure physics (the default) each plan executed in the task's physical "
                    "world (the cup grasped, carried and released by the physics, the contents "
                    "poured, the lid pushed), judged over the whole motion; with --measure "
                    "kinematic the fast check of the planned poses and of goal samples in the "
                    "boxes. The kinematic verdict is always reported too (kinematic_done), and "
                    "where the two differ.")
    p.add_argument("skill", metavar="SKILL.json", help="a skill file written by Skill.save / the GUI")
    p.add_argument("--task", default=None, help="task whose environments to use (default: the skill's own)")
    options.add_jobs(p)
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="run on a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--seed", type=int, default=0, help="planning seed (default 0)")
    p.add_argument("--measure", choices=("physics", "kinematic"), default="physics",
                   help="which verdict task_done is: 'physics' (default: the plan executed in the physical "
                        "world) or 'kinematic' (fast: the planned poses and goal samples in the boxes)")
    p.add_argument("--physics", action="store_const", const="physics", dest="measure",
                   help="the same as --measure physics (kept for scripts written before --measure)")
    p.add_argument("--protocol", default=None, metavar="FILE",
                   help="the study protocol whose [analysis] goal parameters the physics verdict uses "
                        "(pour_fraction: the fraction of the cup's contents that must end in the bowl); "
                        "default protocols/kurenkov2015.toml")
    p.add_argument("--json", action="store_true", help="print the result as JSON instead of a table")
    options.add_progress(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Do `study evaluate` with the parsed `args`; returns the exit status (0 on success)."""
    from ckf.skill import Skill, SkillFormatError
    from ckf.tasks import UnknownTaskError, get_task

    if not 0 <= args.seed <= MAX_SEED:
        print(f"study evaluate: --seed must be a whole number from 0 to {MAX_SEED} (2^63-1), got {args.seed}. "
              "Fix: e.g. --seed 0", file=sys.stderr)
        return 2
    if args.task is not None and not args.task.strip():
        print("study evaluate: --task is empty. Fix: name a task (see `study environments`), or leave out "
              "--task to use the skill's own task", file=sys.stderr)
        return 2
    try:
        skill = Skill.load(args.skill)
    except (SkillFormatError, FileNotFoundError) as e:
        print(f"study evaluate: {e}", file=sys.stderr)
        return 2
    task_name = args.task if args.task is not None else skill.task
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
    from ckf.robustness import MAX_PHYSICS_KEYFRAMES, SchedulerError, connect_scheduler, evaluate

    if args.measure == "physics" and len(skill.keyframes) > MAX_PHYSICS_KEYFRAMES:
        print(f"study evaluate: {args.skill}: {len(skill.keyframes)} c-keyframes, over the limit of "
              f"{MAX_PHYSICS_KEYFRAMES} for executing in physics (--measure physics, the default: about a "
              "minute per 300 c-keyframes on 2 cores). Fix: evaluate it with --measure kinematic (planning "
              "success and the kinematic task check, seconds for 1,000 c-keyframes), or split the skill",
              file=sys.stderr)
        return 2

    from study.analysis_plan import goal_params
    from study.protocol import ProtocolError, load_protocol

    try:
        params = goal_params(load_protocol(args.protocol).raw)
    except ProtocolError as e:
        print(f"study evaluate: --protocol: {e}", file=sys.stderr)
        return 2
    scheduler = None
    if args.scheduler is not None:
        try:  # up front, with a short timeout: not after the environments were built
            scheduler = connect_scheduler(args.scheduler)
        except SchedulerError as e:
            print(f"study evaluate: {e}", file=sys.stderr)
            return 2
    try:
        result = evaluate(skill, task, n_jobs=args.jobs, scheduler=scheduler, seed=args.seed,
                          progress=options.show_bar(args), measure=args.measure, goal_params=params)
    except (EnvironmentDataError, SchedulerError) as e:
        print(f"study evaluate: {e}", file=sys.stderr)
        return 2
    finally:
        if scheduler is not None:
            scheduler.close()
    if args.json:
        doc = result.to_dict()
        for row in doc["results"]:  # the names an experimenter reads: planned / task_done
            row["planned"] = row["success"]
            for key in ("failed_keyframe", "task_keyframe"):   # the numbers a person reads: from 1
                row[f"{key}_number"] = row[key] + 1 if isinstance(row.get(key), int) else None
        doc["keyframe_indexing"] = ("failed_keyframe and task_keyframe are 0-based list indices into the "
                                    "skill's keyframes; failed_keyframe_number and task_keyframe_number "
                                    "count from 1, as the table, the report and the GUI do ('c-keyframe 3')")
        if result.physics_successes is not None and result.kinematic_successes is not None:
            doc["agreement"] = result.total - len(result.disagreements())
        print(json.dumps(doc, indent=2))
    else:
        print(f"skill '{skill.name}' ({len(skill)} c-keyframes) in the {task.name} test environments:")
        print(result.table())
        if args.measure == "physics":
            diff = result.disagreements()
            if not diff:
                print(f"kinematic and physics verdicts agree in all {result.total} environments")
            else:
                print(f"kinematic and physics verdicts agree in {result.total - len(diff)} of {result.total} "
                      "environments (task_done is the physics verdict)")
            for r in diff:
                print(f"verdicts differ in {r.environment}: kinematic check "
                      f"{'does the task' if r.kinematic_done else 'fails'}, physics "
                      f"{'does the task' if r.physics_done else 'fails (' + r.physics_reason + ')'}")
    return 0
