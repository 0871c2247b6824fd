"""`study protocol check FILE`: validate a study protocol, naming the line and field of every error."""

from __future__ import annotations

import argparse
import sys


def register(subparsers) -> None:
    """Add the `study protocol` subcommand, its options and help to `subparsers` (`run` is its func)."""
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
    """Do `study protocol` with the parsed `args`; returns the exit status (0 on success)."""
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
          f"tasks {', '.join(proto.tasks)}"
          + (f" ({proto.task_assignment})" if proto.task_crossed else "")
          + f", practice '{proto.practice_task}', "
          f"{time_phrase(proto.teaching_limit_s)} per {'teaching run' if proto.task_crossed else 'condition'} "
          f"(warning after {time_phrase(proto.warning_s)}), "
          + (f"surveys: before the first condition {', '.join(proto.surveys_before)}; " if proto.surveys_before else
             "surveys: ")
          + f"after each {'teaching run' if proto.task_crossed else 'condition'} "
          f"{', '.join(proto.surveys_after_condition) or 'none'}; "
          f"final {', '.join(proto.surveys_final) or 'none'}")
    for inst in proto.own_instruments.values():  # the protocol's own questionnaires, item by item
        kinds = ", ".join(f"{q.id} ({q.kind}{' 1-%d' % q.high if q.kind == 'likert' else ''}"
                          f"{', reversed' if q.reverse else ''})" for q in inst.questions)
        n, after = len(inst.likert_items), inst.name in proto.surveys_after_condition
        score = (f"; a measure: its score, the mean of its {n} Likert item(s)" if after and n else
                 f"; described: its score, the mean of its {n} Likert items, and each item" if n >= 2 else
                 "; described item by item")
        print(f"  instrument {inst.name} ({inst.title}): {kinds}{score}")
    for line in design_lines(proto):
        print(f"  {line}")
    return 0


def design_lines(proto) -> list[str]:
    """The design, the between factor, the plan and the balance of N, for the check's summary."""
    from analysis.design import Design
    from study.schedule import balance, balanced_ns, orders_per_level

    out = []
    bt = proto.between
    per = orders_per_level(proto)
    kind = {"within": "within subjects", "mixed": "mixed (a between-subjects factor, conditions within)",
            "between": "between subjects (one condition per participant)"}[proto.design_kind]
    out.append(f"design: {kind}")
    if bt is not None:
        levels = "; ".join(f"{lv.id} ({lv.name}): {', '.join(proto.conditions_for(lv.id))}, "
                           f"{per[lv.id]} order(s)" for lv in bt.levels)
        how = "recorded by the experimenter (study session --level)" if bt.measured else "assigned, balanced"
        out.append(f"between-subjects factor '{bt.factor}' ({how}): {levels}")
    elif proto.task_crossed:
        from study.schedule import task_orders
        t = task_orders(proto)
        out.append(f"condition orders: {per[None] // t} ({proto.counterbalance_method})")
    else:
        out.append(f"condition orders: {per[None]} ({proto.counterbalance_method})")
    if proto.task_crossed:
        from study.schedule import task_orders
        how = ("every condition teaches every task, in the participant's task order" if
               proto.task_assignment == "crossed" else "one task per condition, position i teaching the "
               "participant's task order's i-th task")
        runs = len(proto.tasks) * proto.conditions_per_participant if proto.task_assignment == "crossed" else \
            proto.conditions_per_participant
        out.append(f"tasks ({proto.task_assignment}): {how}; {task_orders(proto)} task order(s), balanced "
                   f"together with the condition orders; up to {runs} teaching runs per participant; practice "
                   f"before {'each run' if proto.practice_before == 'each_run' else 'each condition'}")
    plan = Design.from_protocol(proto).plan_or_default()
    tests = ", ".join(f"{p.measure} {p.test}" + (f" (alpha {p.alpha:g})" if p.alpha != plan.alpha else "")
                      for p in plan.primary)
    out.append(f"analysis plan ({'declared' if plan.declared else 'not declared: the default'}, alpha "
               f"{plan.alpha:g}): {tests}")
    if proto.participants is not None:
        warn = balance(proto, proto.participants)
        out.append(f"warning: {warn}" if warn else f"participants: {proto.participants}, balanced")
    else:
        ns = balanced_ns(proto, 60)[:4]
        out.append(f"participants: not given; balanced at {', '.join(map(str, ns))}, ..." if ns else
                   "participants: not given")
    return out
