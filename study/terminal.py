"""A plain terminal front end for the session runner (`study session --terminal`).

The experimenter (or participant) types commands at a prompt; each becomes a runner event.
Kinesthetic keyframes come from the robot front end in a real session; here they are typed as
numbers (`k x y z [qw qx qy qz]`), which is enough to run a study's protocol end to end without
a browser (practice, timing, surveys, logging).

    run_terminal(runner, input_fn=input, print_fn=print)  -> exit code
    run_session(participant, protocol=None, root="sessions", resume=False)  -> exit code

A background thread calls `runner.tick()` so the protocol's warning and time limit happen
while the prompt waits.
"""

from __future__ import annotations

import shlex
import threading
from typing import Callable

from pathlib import Path

from study import runner as R
from study.session.signals import exit_code, signal_name, stopping_on_signals
from study.session.storage import storage_problem

HELP = """commands:
  n | next                      go on (finish this phase)
  a QUESTION ANSWER             answer a survey question (e.g. 'a difficulty 3')
  note TEXT                     experimenter note      pause / resume   the teaching timer
  demo | end | discard          start / end / discard a demonstration (kinesthetic)
  k X Y Z [QW QX QY QZ]         record a keyframe at a position (m), orientation w-x-y-z
  hand [open|closed]            toggle or set the hand
  new [X Y Z]                   new c-keyframe (editor)         sel I         select c-keyframe I
  move X Y Z | size HX HY HZ    move / resize the selected c-keyframe (metres, half-extents)
  del | order I J | edit        delete / reorder / K-GUI: open the editor
  undo                          take back the last editor change
  preview                       plan the current skill          s | status    show the state
  help | quit"""


def _floats(args: list[str], n: int | tuple[int, ...]) -> list[float]:
    ns = (n,) if isinstance(n, int) else n
    if len(args) not in ns:
        raise ValueError(f"expected {' or '.join(map(str, ns))} numbers")
    return [float(a) for a in args]


def parse_command(line: str) -> object | None:
    """A runner event for one typed line (None for an empty line); ValueError if unclear."""
    parts = shlex.split(line)
    if not parts:
        return None
    cmd, args = parts[0].lower(), parts[1:]
    if cmd in ("n", "next"):
        return R.Next()
    if cmd in ("a", "answer"):
        if len(args) < 1:
            raise ValueError("usage: a QUESTION ANSWER")
        return R.SurveyAnswer(args[0], " ".join(args[1:]) if len(args) > 1 else None)
    if cmd == "note":
        return R.Note(" ".join(args))
    if cmd == "pause":
        return R.Pause(" ".join(args))
    if cmd == "resume":
        return R.Resume(" ".join(args))
    if cmd == "demo":
        return R.DemonstrationStarted()
    if cmd == "end":
        return R.DemonstrationEnded()
    if cmd == "discard":
        return R.DemonstrationDiscarded()
    if cmd == "k":
        v = _floats(args, (3, 7))
        return R.KeyframeRecorded(v[:3], v[3:] if len(v) == 7 else [0.0, 1.0, 0.0, 0.0])
    if cmd == "hand":
        return R.HandToggled(hand=args[0] if args else None)
    if cmd == "new":
        return R.GuiCreate(center=_floats(args, 3) if args else None)
    if cmd == "sel":
        return R.GuiSelect(int(args[0]) if args else None)
    if cmd == "move":
        return R.GuiMove(_floats(args, 3))
    if cmd == "size":
        return R.GuiResize(_floats(args, 3))
    if cmd == "del":
        return R.GuiDelete()
    if cmd == "order":
        return R.GuiReorder(int(args[0]), int(args[1]))
    if cmd == "edit":
        return R.OpenEditor()
    if cmd == "undo":
        return R.GuiUndo()
    if cmd == "preview":
        return R.PreviewRequest()
    raise ValueError(f"unknown command {cmd!r} (type help)")


def describe(view: dict) -> str:
    """A few lines on `view` for the terminal: phase, condition and task, teaching time, demonstrations
    and the skill, each survey question with its scale and answer, the live-feedback score."""
    lines = [f"== {view['phase']}" + (f": condition {view['condition']} ({view['mode']}), task {view['task']}, "
                                     f"position {view['position']}" if view["condition"] else "")]
    if view["phase"] == "teaching":
        lines.append(f"   time {view['elapsed_s'] / 60:.1f} min, {view['remaining_s'] / 60:.1f} min left"
                     + (" (paused)" if view["paused"] else ""))
    if view["skill"] is not None:
        kfs = view["skill"]["keyframes"]
        lines.append(f"   {view['demonstrations']} demonstration(s); skill: {len(kfs)} c-keyframe(s)"
                     + (f"; selected {view['selected']}" if view["selected"] is not None else ""))
    for q in view["questions"]:
        ans = view["answers"].get(q["id"], "")
        scale = (f"[{q['low']}-{q['high']}: {q['labels'][0]} .. {q['labels'][1]}]" if q["kind"] == "likert"
                 else "[" + " / ".join(f"{c} = {q.get('choice_labels', {}).get(c, c)}" if q.get("choice_labels",
                                       {}).get(c, c) != c else c for c in q["choices"]) + "]"
                 if q["kind"] == "choice" else _number_scale(q) if q["kind"] == "number" else "[text]")
        lines.append(f"   {q['id']}: {q['text']} {scale} {ans!s}")
    if view.get("feedback_result"):  # live robustness feedback (conditions with feedback = "robustness")
        lines.append("   " + feedback_line(view["feedback_result"]))
    return "\n".join(lines)


def _number_scale(q: dict) -> str:
    lo, hi = q.get("minimum"), q.get("maximum")
    if lo is not None and hi is not None:
        return f"[a number, {lo:g}-{hi:g}]"
    return f"[a number{f', at least {lo:g}' if lo is not None else ''}{f', at most {hi:g}' if hi is not None else ''}]"


def feedback_line(fb: dict) -> str:
    """The one-line training score of a feedback result (view()["feedback_result"] or its notice)."""
    return f"feedback: works in {fb.get('n_ok')} of {fb.get('n_total')} practice scenes"


def run_terminal(runner: R.Runner, input_fn: Callable[[str], str] = input,
                 print_fn: Callable[..., None] = print, tick_interval: float = 0.25) -> int:
    """Run `runner`'s session from a terminal: read commands (type help) until the session is done;
    returns 0 when it is done, 1 when stopped first (quit, end of input, a disk error): it stays resumable."""
    stop = threading.Event()

    def on_notice(n: R.Notice) -> None:
        if n.kind == "phase":
            print_fn("\n" + n.data.get("instructions", ""))
            print_fn(describe(n.data))
        elif n.kind == "warning":
            print_fn(f"\n*** {n.data.get('text', 'one minute left')} ***")
        elif n.kind == "locked":
            print_fn("\n*** time is up: teaching is locked ***")
        elif n.kind == "preview_result":  # the page's words: the plan and what its execution did
            from study.teach.reasons import preview_outcome

            ok, _, text = preview_outcome(n.data)
            print_fn(f"preview: {'success' if ok else 'failed'}: {text}")
        elif n.kind == "feedback_result" and n.data.get("view"):
            print_fn(feedback_line(n.data["view"]))
        elif n.kind == "done":
            print_fn(f"session complete; log in {n.data.get('folder')}")

    def ticker() -> None:
        while not stop.wait(tick_interval):
            try:
                runner.tick()
            except Exception:
                return

    runner.subscribe(on_notice)
    print_fn(runner.instructions())
    print_fn(describe(runner.view()))
    print_fn("type help for commands")
    th = threading.Thread(target=ticker, daemon=True)
    th.start()
    try:
        while not runner.done:
            try:
                line = input_fn(f"{runner.phase}> ")
            except EOFError:
                print_fn("\nend of input: the session is saved; continue it later with --resume")
                return 1
            if line.strip().lower() in ("quit", "exit", "q"):
                print_fn("stopped: the session is saved; continue it later with --resume")
                return 1
            if line.strip().lower() in ("help", "?"):
                print_fn(HELP)
                continue
            if line.strip().lower() in ("s", "status"):
                print_fn(describe(runner.view()))
                continue
            try:
                ev = parse_command(line)
                if ev is not None:
                    runner.handle(ev)
            except (ValueError, IndexError) as e:
                print_fn(f"  ! {e}")
            except OSError as e:  # the log cannot be written (full or read-only disk): stop cleanly
                print_fn(storage_problem(runner.folder, e))
                return 1
        return 0
    except KeyboardInterrupt as e:  # Ctrl-C, or SIGTERM/SIGHUP inside stopping_on_signals()
        why = signal_name(e)
        print_fn(f"\nstopped by {why}: the session is saved; continue it later with --resume")
        return exit_code(e)
    finally:
        stop.set()
        try:
            runner.close()
        except OSError as e:
            print_fn(storage_problem(runner.folder, e))


def run_session(participant: str, protocol=None, root: str = "sessions", resume: bool = False,
                input_fn: Callable[[str], str] = input, print_fn: Callable[..., None] = print,
                level: str | None = None) -> int:
    """`study session --terminal`: open (or resume) the participant's session and run it here."""
    import sys

    try:
        runner = R.Runner(protocol, participant, root=root, resume=resume, level=level)
    except (R.SessionExists, R.NothingToResume, ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # read-only or full disk before the session started
        print(storage_problem(Path(root) / participant, e), file=sys.stderr)
        return 2
    with stopping_on_signals():
        return run_terminal(runner, input_fn=input_fn, print_fn=print_fn)


main = run_session
